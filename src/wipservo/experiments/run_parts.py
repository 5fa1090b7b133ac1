"""Run a run's assembled components (:func:`wipservo.experiments.assemble.assemble`,
:func:`wipservo.experiments.annulus.annulus_parts`) and attach its metrics."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..sim import SimResult, simulate
from ..sim.actuators import ActuatedWIPPlant
from .claims import jsonable

__all__ = ["run_assembled"]


def run_assembled(b: Mapping[str, Any], engine: str | None = None,
                  values: Mapping[str, Any] | None = None) -> SimResult:
    """Run assembled components; the result carries ``meta["metrics"]`` (annulus:
    :func:`~wipservo.experiments.annulus.annulus_metrics`; balance:
    :func:`~wipservo.experiments.balance.scenario_metrics`), ``meta["physics"]`` and,
    for a study's run, ``meta["study_values"]``."""
    from ._engine import default_engine
    from .physics import describe_plant

    engine = engine or default_engine()
    meta = dict(b["meta"])
    if values is not None:
        meta["study_values"] = jsonable(dict(values))
    if isinstance(b["plant"], ActuatedWIPPlant):
        meta["actuators"] = b["plant"].describe()
    kwargs: dict[str, Any] = {"meta": meta}
    if b["sensors"] is not None:
        meta["sensors"] = b["sensors"].noise.to_dict()
        kwargs["sensors"] = b["sensors"]
    res = simulate(b["plant"], b["controller"], b["state0"], b["reference"], b["config"],
                   engine=engine, **kwargs)
    res.meta.setdefault("engine", "python")
    res.plant_kind = b["plant_kind"]  # type: ignore[attr-defined]
    if b["scenario"] == "annulus":
        from .annulus_metrics import annulus_metrics

        m = annulus_metrics(res, b["task"], b["camera"])
        res.meta["metrics"] = jsonable(m) if values is not None else m
    else:
        from .balance import scenario_metrics

        o = b["options"]
        try:
            m = scenario_metrics(res, v_d=o["v_d"], omega_d=o["omega_d"], rho0=o["rho0"])
        except (ValueError, IndexError):  # a run too short for the windows
            m = {"max_abs_rho": float(np.max(np.abs(res["rho"]))) if len(res.t) else None}
        m = dict(m)
        m["rms_rho"] = m.get("rho_rms_all")
        m["completion_time"] = None  # a fixed-duration scenario has no completion time
        res.meta["metrics"] = jsonable(m)
    res.meta["physics"] = describe_plant(b["plant"])
    return res

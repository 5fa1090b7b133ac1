"""What both drivers of the one tick share: the engine names, the initial state's
array and the :class:`~wipservo.sim.SimResult` built from an episode's arrays.

The interpreted driver (:mod:`wipservo.sim.simulator`) and the compiled one
(:mod:`wipservo.sim.compiled`) both build their results here, so neither imports the
other for it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics.state import N_STATE, STATE_NAMES, WIPState
from ..errors import InputError
from . import layout as lay
from .config import SimConfig
from .episode import end_message
from .pack import Episode
from .result import STATUSES, SimResult

__all__ = ["ENGINES", "state_array", "result_from_arrays"]

ENGINES = ("auto", "compiled", "python")


def state_array(state0: WIPState | np.ndarray | None) -> np.ndarray:
    """The 9-state array of an initial state (zeros for ``None``), validated."""
    s = state0.to_array() if isinstance(state0, WIPState) else (
        np.zeros(N_STATE) if state0 is None else np.array(state0, dtype=float))
    if s.shape != (N_STATE,) or not np.all(np.isfinite(s)):
        raise InputError(f"state0: expected {N_STATE} finite values {STATE_NAMES}, got {s}")
    return s


def result_from_arrays(ep: Episode, X: np.ndarray, rec: np.ndarray, frames: np.ndarray,
                       config: SimConfig, meta: dict[str, Any], plant: Any,
                       message: str | None = None, info_cols: dict[str, np.ndarray] | None = None,
                       hook_frames: dict[str, list[float]] | None = None) -> SimResult:
    """The :class:`SimResult` of an episode from its state and record arrays."""
    n, nf = int(X[lay.X_NREC]), int(X[lay.X_NFR])
    code = int(X[lay.X_STATUS])
    status = STATUSES[code] if code >= 0 else "running"
    if message is None:
        message = end_message(ep.P, ep.I, X, config.duration, ep.input_names)
    info: dict[str, np.ndarray] = {}
    if info_cols is not None:
        info = {k: v[:n].copy() for k, v in info_cols.items()}
    elif X[lay.X_INFO_SEEN] != 0.0:
        names = lay.INFO_NAMES.get(int(ep.I[lay.I_CTRL]), ())
        info = {name: rec[:n, lay.R_INFO + i].copy() for i, name in enumerate(names)}
    fr: dict[str, np.ndarray] = {"t": frames[:nf, 0].copy()}
    if ep.frame_kind == "visual":
        cols = lay.FRAME_BASE + (lay.FRAME_SERVO if X[lay.X_SERVO_RAN] != 0.0 else ())
        fr.update({c: frames[:nf, 1 + i].copy() for i, c in enumerate(cols)})
    if hook_frames:
        fr.update({k: np.asarray(v, dtype=float) for k, v in hook_frames.items()})
    res_meta = dict(meta)
    res_meta.setdefault("config", config.to_dict())
    res_meta.setdefault("plant", plant.name)
    if hasattr(plant, "params"):
        res_meta.setdefault("robot", plant.params.to_dict())
    return SimResult(status=status, message=message, t=rec[:n, lay.R_T].copy(),
                     states=rec[:n, lay.R_S:lay.R_S + 9].copy(),
                     u_cmd=rec[:n, lay.R_UCMD:lay.R_UCMD + 2].copy(),
                     u=rec[:n, lay.R_U:lay.R_U + 2].copy(),
                     ref=rec[:n, lay.R_REF:lay.R_REF + 2].copy(),
                     info=info, frames=fr, meta=res_meta, input_names=tuple(ep.input_names),
                     measured=rec[:n, lay.R_MEAS:lay.R_MEAS + 9].copy())

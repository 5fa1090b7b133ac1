"""The record of one run and its lossless ``.npz`` / CSV storage (SPEC.md 4)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_path, save_npz
from ..dynamics.state import STATE_NAMES

__all__ = ["SimResult", "STATUSES", "FAILURE_STATUSES"]

STATUSES = ("completed", "done", "fell", "lost_landmark", "timeout", "diverged", "off_goal",
            "wheel_lift", "wheel_slip")
#: ``off_goal``: the servo declared DONE from its estimates, but the true state was not at
#: the goal and at rest (the end rule judges on the plant state). ``wheel_lift`` /
#: ``wheel_slip``: the analytic plant's model no longer holds (a wheel's normal force
#: went negative, or it needs more friction than the ground's coefficient).
FAILURE_STATUSES = ("fell", "lost_landmark", "timeout", "diverged", "off_goal",
                    "wheel_lift", "wheel_slip")


@dataclass
class SimResult:
    """Time series and outcome of one closed-loop run.

    Attributes
    ----------
    status : str
        One of ``STATUSES``.
    message : str
        Human-readable reason for the status (time and field for ``diverged``).
    t : ndarray, shape (N,)
        Time of each record [s].
    states : ndarray, shape (N, 9)
        Plant state, columns ``state_names``.
    u_cmd, u : ndarray, shape (N, 2)
        Commanded and applied (saturated) plant input held over the step that follows.
    ref : ndarray, shape (N, 2)
        Velocity command (v_d [m/s], omega_d [rad/s]) in force.
    info : dict of str to ndarray (N,)
        Balance-controller diagnostics at the record times.
    frames : dict of str to ndarray
        Per-camera-frame records (key ``"t"`` holds the frame times).
    meta : dict
        JSON-able description: scenario, parameters, configuration, metrics.
    measured : ndarray, shape (N, 9), optional
        The balance controller's measured state at the record times (the sensors'
        output, columns ``state_names``; nan before the first control tick), beside the
        true ``states``.
    """

    status: str
    message: str
    t: np.ndarray
    states: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    ref: np.ndarray
    info: dict[str, np.ndarray] = field(default_factory=dict)
    frames: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = ("tau_l", "tau_r")
    measured: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        """Column by state name (``res["rho"]``), input name or info key."""
        if name in self.state_names:
            return self.states[:, self.state_names.index(name)]
        if name in self.input_names:
            return self.u[:, self.input_names.index(name)]
        if name in ("v_d", "omega_d"):
            return self.ref[:, ("v_d", "omega_d").index(name)]
        if name == "t":
            return self.t
        if name in self.info:
            return self.info[name]
        if (name.endswith("_meas") and self.measured is not None
                and name[:-5] in self.state_names):
            return self.measured[:, self.state_names.index(name[:-5])]
        raise KeyError(f"{name!r}: not a state, measured state (NAME_meas), input, "
                       "reference or info column")

    @property
    def ok(self) -> bool:
        """True unless the run ended in a failure status."""
        return self.status not in FAILURE_STATUSES

    @property
    def t_end(self) -> float:
        """Time of the last record [s]."""
        return float(self.t[-1]) if len(self.t) else 0.0

    # ------------------------------------------------------------------ storage
    def save(self, path: str | Path) -> Path:
        """Write everything to a compressed ``.npz`` that :meth:`load` restores exactly."""
        path = Path(path)
        arrays: dict[str, np.ndarray] = {
            "t": self.t, "states": self.states, "u_cmd": self.u_cmd, "u": self.u,
            "ref": self.ref,
        }
        if self.measured is not None:
            arrays["measured"] = self.measured
        arrays.update({f"info__{k}": v for k, v in self.info.items()})
        arrays.update({f"frames__{k}": v for k, v in self.frames.items()})
        header = {"status": self.status, "message": self.message, "meta": self.meta,
                  "state_names": list(self.state_names), "input_names": list(self.input_names)}
        arrays["header_json"] = np.array(json.dumps(header, default=_json_default))
        if not path.name.endswith(".npz"):  # as numpy.savez_compressed does
            path = path.with_name(path.name + ".npz")
        return save_npz(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header_json"]))
            info = {k[6:]: z[k] for k in z.files if k.startswith("info__")}
            frames = {k[8:]: z[k] for k in z.files if k.startswith("frames__")}
            return cls(status=header["status"], message=header["message"], t=z["t"],
                       states=z["states"], u_cmd=z["u_cmd"], u=z["u"], ref=z["ref"],
                       info=info, frames=frames, meta=header["meta"],
                       state_names=tuple(header["state_names"]),
                       input_names=tuple(header["input_names"]),
                       measured=z["measured"] if "measured" in z.files else None)

    def columns(self) -> dict[str, np.ndarray]:
        """All per-step series as named 1-D columns."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        cols.update({n: self.states[:, i] for i, n in enumerate(self.state_names)})
        cols.update({f"{n}_cmd": self.u_cmd[:, i] for i, n in enumerate(self.input_names)})
        cols.update({n: self.u[:, i] for i, n in enumerate(self.input_names)})
        cols["v_d"], cols["omega_d"] = self.ref[:, 0], self.ref[:, 1]
        if self.measured is not None:
            cols.update({f"{n}_meas": self.measured[:, i]
                         for i, n in enumerate(self.state_names)})
        cols.update(self.info)
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the per-step columns as CSV (full float precision)."""
        path = Path(path)
        cols = self.columns()
        data = np.column_stack([np.asarray(c, dtype=float) for c in cols.values()])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="",
                       fmt="%.17g")
        return path

    def to_dataframe(self) -> Any:
        """The per-step columns as a pandas DataFrame (needs pandas installed)."""
        from .._optional import require

        pd = require("pandas", "SimResult.to_dataframe")
        return pd.DataFrame(self.columns())

    def summary(self) -> dict[str, Any]:
        """Status, duration and basic attitude metrics, JSON-able."""
        rho = self["rho"] if len(self.t) else np.zeros(1)
        return {"status": self.status, "message": self.message, "t_end": self.t_end,
                "max_abs_rho": float(np.max(np.abs(rho))),
                "rms_rho": float(np.sqrt(np.mean(rho**2))),
                "max_abs_tau": float(np.max(np.abs(self.u))) if len(self.u) else 0.0}


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")

"""What the environments share: argument checks, stepping the loop, the side view.

Each environment holds an :class:`~wipservo.envs._loop.EnvLoop` (the closed loop's flat
arrays) and steps it an action at a time on the compiled or the interpreted tick.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from ..dynamics.state import S_RHO, S_THL, S_THR, S_V
from ..errors import InputError
from ..params import WIPParams
from ..sim import SimResult
from ._loop import EnvLoop

__all__ = ["SimEnv", "check_positive", "check_multiple", "check_steps", "END_FAIL"]

#: The end statuses that are a failure (terminated, with a penalty where one applies).
END_FAIL = ("fell", "diverged", "lost_landmark", "off_goal", "wheel_lift", "wheel_slip")


def check_positive(name: str, value: Any) -> float:
    x = float(value)
    if not (x > 0 and math.isfinite(x)):
        raise InputError(f"{name} = {value!r}: must be a positive finite number")
    return x


def check_multiple(name: str, value: float, dt: float) -> None:
    """An action interval must be a whole number of plant steps (it is held over them)."""
    ratio = value / dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise InputError(f"{name} = {value!r}: must be a positive integer multiple of "
                         f"dt = {dt!r}")


def check_steps(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"max_episode_steps = {value!r}: must be an integer >= 1")
    return int(value)


class SimEnv(gym.Env):  # type: ignore[misc]
    """Shared stepping, rendering and record access."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    _loop: EnvLoop
    _n_sub: int
    _steps: int
    max_episode_steps: int
    _render_fig: Any = None

    def _init_render(self, render_mode: str | None, action_dt: float) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode = {render_mode!r}: allowed None or "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / action_dt)))}
        self._render_fig = None

    def _sim_seed(self) -> int:
        return int(self.np_random.integers(0, 2**31 - 1))

    def _require_reset(self) -> None:
        if not getattr(self, "_was_reset", False):
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")

    def _advance(self, action: tuple[float, float]) -> str | None:
        """Run one action interval (``_n_sub`` plant steps) with ``action`` held; the end
        status or None."""
        status = self._loop.advance(self._n_sub, action)
        self._steps += 1
        return status

    @property
    def t(self) -> float:
        """Simulation time of the current state [s]."""
        return self._loop.t

    @property
    def state(self) -> np.ndarray:
        """A copy of the true 9-state ``[x, y, psi, rho, v, omega, rhodot, th_l, th_r]``."""
        return self._loop.state

    @property
    def engine(self) -> str:
        """The engine that steps the loop: ``"compiled"`` or ``"python"``."""
        return self._loop.engine

    def result(self) -> SimResult:
        """The episode so far as a :class:`~wipservo.sim.SimResult` (status ``running``
        until it ends)."""
        return self._loop.result(self.config, self._meta())

    # ----------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """With ``render_mode="rgb_array"``: an (H, W, 3) uint8 side view of the robot."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass "
                            "render_mode='rgb_array' to the constructor")
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from ..viz.animate import RobotSideView

        p = self._render_params()
        if self._render_fig is None:
            fig = Figure(figsize=(4.0, 3.2), dpi=80)
            FigureCanvasAgg(fig)
            ax = fig.add_subplot(1, 1, 1)
            side = RobotSideView(ax, p.wheel_radius, p.body_height, self._render_mount(),
                                 p.com_height, window=0.9 * (p.wheel_radius + p.body_height))
            text = ax.set_title("", fontsize=9, family="monospace")
            fig.subplots_adjust(left=0.16, right=0.97, top=0.88, bottom=0.12)
            self._render_fig = (fig, side, text)
        fig, side, text = self._render_fig
        s = self._loop.state
        wheel = 0.5 * float(s[S_THL] + s[S_THR])
        side.update(p.wheel_radius * wheel, float(s[S_RHO]), wheel)
        text.set_text(f"t = {self._loop.t:6.2f} s  rho = {s[S_RHO]:+.3f}  v = {s[S_V]:+.2f}")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def _meta(self) -> dict[str, Any]:
        raise NotImplementedError

    def _render_params(self) -> WIPParams:
        raise NotImplementedError

    def _render_mount(self) -> float | None:
        return None

    def close(self) -> None:
        """Release the render figure (safe to call more than once)."""
        self._render_fig = None

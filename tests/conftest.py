"""Shared fixtures: every closed-loop test can run on both execution modes."""

from __future__ import annotations

import pytest

# Before any test module imports mujoco: the package picks MuJoCo's offscreen GL backend
# (egl, else osmesa) at its import, and mujoco fixes its backend when it is imported (glfw,
# which aborts the process at the first render without a display).
import wipservo.plants.mujoco  # noqa: F401

#: The execution modes of the one closed loop (wipservo.sim.episode.tick).
ENGINE_MODES = ("python", "compiled")


@pytest.fixture(params=ENGINE_MODES)
def engine(request: pytest.FixtureRequest) -> str:
    """The execution mode a closed-loop test runs on (interpreted or compiled)."""
    return request.param

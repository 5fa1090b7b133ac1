"""Shared fixtures: every closed-loop test can run on both execution modes."""

from __future__ import annotations

import pytest

#: The execution modes of the one closed loop (wipservo.sim.episode.tick).
ENGINE_MODES = ("python", "compiled")


@pytest.fixture(params=ENGINE_MODES)
def engine(request: pytest.FixtureRequest) -> str:
    """The execution mode a closed-loop test runs on (interpreted or compiled)."""
    return request.param

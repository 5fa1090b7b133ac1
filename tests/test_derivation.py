"""``eom_q`` against the sympy derivation of tools/derive_wip.py (equations.md 1.3-1.5).

The tool derives H, C, G by projecting the full-coordinate Euler-Lagrange equations onto
the rolling constraints; it shares no code with ``wipservo.dynamics``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import sympy as sp

TOOL = Path(__file__).resolve().parents[1] / "tools" / "derive_wip.py"
TOL = 1e-12


def _load_tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("derive_wip", TOOL)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["derive_wip"] = mod  # dataclasses need the module registered
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tool() -> ModuleType:
    return _load_tool()


def test_eom_q_matches_projected_lagrangian(tool: ModuleType) -> None:
    """H, C, G, Q of eom_q equal the derived ones at 50 random states, both presets."""
    result = tool.check_against_eom_q(n=50, seed=12345)
    assert set(result) == {"segway_rmp200", "pathak"}
    for preset, errs in result.items():
        for key, err in errs.items():
            assert err < TOL, f"{preset}: {key} max rel err {err:.3e}"


def test_naive_substitution_drops_the_warning_terms(tool: ModuleType) -> None:
    """The naive shortcut has the same H but misses exactly the terms of equations.md 1.3."""
    terms = tool.naive_missing_terms()
    assert all(sp.simplify(e) == 0 for e in terms["H"])
    assert all(sp.simplify(e) == 0 for e in terms["xi_residual"])
    assert all(sp.simplify(e) == 0 for e in terms["q_residual"])
    # and the dropped terms are really there (not zero), so the check can fail
    assert any(sp.simplify(e) != 0 for e in terms["xi"])
    assert tool.check_naive_numeric(n=10, seed=3) < TOL


def test_derived_model_structure(tool: ModuleType) -> None:
    """Sanity of the derivation itself: H symmetric, G = [0, 0, -M_b g L sin rho]."""
    m = tool.derive_q_model()
    assert sp.simplify(m.H - m.H.T) == sp.zeros(3, 3)
    Mb, L, g = (tool.PARAM_SYMBOLS[i] for i in (0, 2, 10))
    rho = tool.Q_SYMBOLS[2]
    assert sp.simplify(m.G - sp.Matrix([0, 0, -Mb * g * L * sp.sin(rho)])) == sp.zeros(3, 1)


def test_main_reports_success(tool: ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    assert tool.main() == 0
    assert "ALL CHECKS PASSED" in capsys.readouterr().out

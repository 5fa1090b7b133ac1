"""One kernel per driver whatever the hooks, ``wipservo compile``, the compile's progress.

The closed loop compiles once: a jitted user controller or the rendered camera is an
argument of the same cached kernel (its own small compile), never a new variant of the
loop (issue 20: a user hook costs seconds, not the loop's compile again).
"""

from __future__ import annotations

import io
import json
import logging
import time

import numba
import numpy as np
import pytest
from click.testing import CliRunner

from wipservo import WIPParams
from wipservo.control.pfl import PFLController
from wipservo.sim import SimConfig, WIPPlant, WIPState, simulate
from wipservo.sim.compiled import pack_episode, run_batch_packed, run_compiled

P = WIPParams()


@numba.njit
def _pd(t, m, v_d, omega_d):  # noqa: ANN001, ANN202 - a user controller
    u = -60.0 * m[3] - 8.0 * m[6] + 0.5 * v_d
    return u, u


def test_one_kernel_serves_builtin_and_jitted_controllers_in_runs_and_batches() -> None:
    from wipservo.sim import _jit

    assert set(_jit.KERNELS) == {"episode", "batch", "no_controller", "no_camera",
                                 "roi_camera"}
    cfg = SimConfig(duration=0.3)
    s0 = WIPState(rho=0.02)
    a = run_compiled(WIPPlant(P), PFLController(P), (0.2, 0.0), cfg, s0)
    b = run_compiled(WIPPlant(P), _pd, (0.2, 0.0), cfg, s0)
    ref = simulate(WIPPlant(P), _pd, s0, (0.2, 0.0), cfg, engine="python")
    assert a.status == "completed" and b.meta["engine"] == "compiled"
    assert np.array_equal(b.states, ref.states) and np.array_equal(b.u, ref.u)
    eps = [pack_episode(WIPPlant(P), c, (0.2, 0.0), cfg) for c in (_pd, _pd)]
    S0 = np.tile(s0.to_array(), (2, 1))
    par = run_batch_packed(eps, S0, [0, 1])
    ser = run_batch_packed(eps, S0, [0, 1], parallel=False)
    assert np.array_equal(par.episode_state, ser.episode_state, equal_nan=True)
    assert np.array_equal(par.final_state[0], b.states[-1])
    # one compiled signature each, and no more can appear (compiling is disabled)
    assert len(_jit.run_episode_kernel.dispatcher.signatures) == 1
    assert len(_jit._batch_kernel.dispatcher.signatures) == 1


def test_compile_progress_counts_seconds_on_a_terminal(monkeypatch) -> None:
    """The announcement line, a running count of seconds (on a terminal only) and the
    time at the end."""
    from wipservo.sim import _jit

    err = io.StringIO()
    monkeypatch.setattr(_jit.sys, "stderr", err)
    monkeypatch.setattr(_jit, "_stderr_is_terminal", lambda: True)
    log = logging.getLogger("wipservo")
    handler = logging.StreamHandler(err)
    old_level = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        with _jit.compiling("a test kernel"):
            time.sleep(3.5)
    finally:
        log.removeHandler(handler)
        log.setLevel(old_level)
    text = err.getvalue()
    assert "compiling a test kernel (once: it is cached afterwards" in text
    assert "\rwipservo: compiling... " in text
    assert "compiled a test kernel in " in text
    monkeypatch.setattr(_jit, "_stderr_is_terminal", lambda: False)
    quiet = io.StringIO()
    monkeypatch.setattr(_jit.sys, "stderr", quiet)
    with _jit.compiling("x"):
        time.sleep(1.5)
    assert quiet.getvalue() == ""  # no handler: nothing; and never a counter in a log


@pytest.mark.slow
def test_compile_command_builds_every_kernel() -> None:
    from wipservo.cli.main import cli
    from wipservo.sim import _jit

    res = CliRunner().invoke(cli, ["compile", "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(_jit.KERNELS) <= set(out["seconds"])
    assert {"render_frame", "roi_detect_image"} <= set(out["seconds"])
    assert all(not _jit.is_cold(k) for k in _jit.KERNELS.values())
    again = CliRunner().invoke(cli, ["compile"], catch_exceptions=False)
    assert again.exit_code == 0 and "every kernel was cached already" in again.stdout


def test_reproduce_names_the_compile_as_its_own_stage(monkeypatch) -> None:
    """Cold kernels: a stage that says it compiles, before the scenario stages; warm, or
    the interpreted engine: no such stage."""
    import wipservo.sim.precompile as pc
    from wipservo.experiments.reproduce import compile_stage

    built: list[object] = []
    monkeypatch.setattr(pc, "compile_all", lambda progress=None, names=None: built.append(names))
    said: list[str] = []
    monkeypatch.setattr(pc, "cold_kernels", lambda: ["episode", "roi_camera"])
    monkeypatch.delenv("WIPSERVO_ENGINE", raising=False)
    assert compile_stage(said.append) is True
    assert said == ["compiling the closed loop (once: it is cached afterwards; about 40 s "
                    "on 2 cores)"]
    assert built == [pc.LOOP_KERNELS]
    assert compile_stage(said.append, extended=True) and built[-1] is None  # every kernel
    monkeypatch.setattr(pc, "cold_kernels", lambda: ["roi_camera"])
    assert compile_stage(said.append) is False  # the camera only for --extended
    monkeypatch.setattr(pc, "cold_kernels", lambda: [])
    assert compile_stage(said.append, extended=True) is False
    monkeypatch.setattr(pc, "cold_kernels", lambda: ["episode"])
    monkeypatch.setenv("WIPSERVO_ENGINE", "python")
    assert compile_stage(said.append) is False
    assert len(said) == 2

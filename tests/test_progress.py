"""Progress lines of the long commands and numbers rounded to their meaning."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import pytest
from click.testing import CliRunner

from wipservo.cli._progress import Stages, fmt_metric
from wipservo.cli.main import cli

FAST_KIN = ["--set", "sim.dt=0.02", "--set", "sim.control_dt=0.02"]


def test_fmt_metric_rounds_to_meaning():
    assert fmt_metric("completion_time", 56.480000000000004) == "56.48 s"
    assert fmt_metric("switches", 6) == "6"
    assert fmt_metric("max_abs_beta", 0.43640123456) == "0.4364 rad"
    assert fmt_metric("final_e_r", -0.00992812345) == "-0.009928 m"
    assert fmt_metric("rms_rho", float("nan")) == "nan rad"
    assert fmt_metric("status", "done") == "done"


def test_run_prints_rounded_metrics_and_a_finishing_line():
    res = CliRunner().invoke(cli, ["run", "--scenario", "annulus", "--plant", "kinematic",
                                   *FAST_KIN], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    m = re.search(r"completion_time\s+(\S+) s\n", res.stdout)
    assert m and re.fullmatch(r"\d+\.\d\d", m.group(1)), res.stdout
    assert not re.search(r"\d\.\d{6,}", res.stdout)  # no raw floats
    assert re.search(r"max_abs_beta\s+\d\.\d{3,4} rad", res.stdout)
    assert re.search(r"^wipservo: running annulus \[kinematic\]: done in \d+\.\d s$",
                     res.stderr, re.M), res.stderr
    js = CliRunner().invoke(cli, ["run", "--scenario", "annulus", "--plant", "kinematic",
                                  "--json", *FAST_KIN], catch_exceptions=False)
    assert "done in" not in js.output  # --json: the output is for a program
    t = json.loads(js.output)["metrics"]["completion_time"]
    assert m.group(1) == f"{t:.2f}"  # JSON keeps full precision, the text rounds it


def test_stages_one_finishing_line_each_and_the_last_after_the_work(monkeypatch, tmp_path):
    """reproduce: every stage started gets exactly one finishing line, and the last one
    comes after all the work (the old bar read 100 % during --extended's last minute)."""
    import click

    import wipservo.experiments.reproduce as rp

    def fake(out_dir, *, quick, progress, extended):
        for s in ("balance", "camera", "annulus", "mujoco (--extended)"):
            progress(s)
            click.echo(f"working on {s}", err=True)
        click.echo("ALL WORK DONE", err=True)
        return {"claims": [], "figures": [], "wall_time_s": 1.0}

    monkeypatch.setattr(rp, "reproduce", fake)
    res = CliRunner().invoke(cli, ["reproduce", "--out", str(tmp_path)],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    lines = res.stderr.splitlines()
    done = [ln for ln in lines if ": done in " in ln]
    assert [d.split(": ")[2] for d in done] == ["balance", "camera", "annulus",
                                                "mujoco (--extended)"]
    assert lines.index(done[-1]) > lines.index("ALL WORK DONE")
    for k, s in enumerate(("balance", "camera", "annulus")):
        assert lines.index(done[k]) > lines.index(f"working on {s}")
        assert lines.index(done[k]) < lines.index(f"working on {done[k + 1].split(': ')[2]}")


def test_stages_start_lines_on_a_terminal_and_none_for_a_failed_stage(capsys):
    with pytest.raises(ValueError), Stages("x: ", show_start=True) as st:
        st("first")
        st("second")
        raise ValueError("bad")
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "wipservo: x: first..." and err[1].startswith("wipservo: x: first: done")
    assert err[2] == "wipservo: x: second..." and len(err) == 3


def test_animate_prints_its_frames(tmp_path):
    import numpy as np

    from wipservo.sim.result import SimResult

    n = 11
    SimResult("completed", "", np.linspace(0, 1, n), np.zeros((n, 9)), np.zeros((n, 2)),
              np.zeros((n, 2)), np.zeros((n, 2))).save(tmp_path / "r.npz")
    res = CliRunner().invoke(cli, ["animate", str(tmp_path / "r.npz"), "--fps", "4"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert re.search(r"^wipservo: rendered 5 frames in \d+\.\d s$", res.stderr, re.M)


def test_cold_kernel_is_announced_once(tmp_path):
    """A kernel with no cache entry is announced before its first call (and its time
    after); a second process finds the cache and says nothing."""
    (tmp_path / "kmod.py").write_text(textwrap.dedent("""
        from numba import njit

        @njit(cache=True)
        def f(x):
            return x + 1.0
    """))
    script = textwrap.dedent("""
        import logging, sys
        sys.path.insert(0, sys.argv[1])
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
        import kmod
        from wipservo.sim import _jit
        print("cold", _jit.is_cold(kmod.f))
        print("value", _jit.call_kernel(kmod.f, 1.0), _jit.call_kernel(kmod.f, 2.0))
        print("cold after", _jit.is_cold(kmod.f))
    """)
    runs = [subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True,
                           text=True, check=True, timeout=600) for _ in range(2)]
    first, second = runs
    assert "cold True" in first.stdout and "value 2.0 3.0" in first.stdout
    assert "cold after False" in first.stdout
    assert first.stderr.count("compiling the closed loop") == 1
    assert first.stderr.count("compiled the closed loop in") == 1
    assert "cold False" in second.stdout and "compiling" not in second.stderr

"""Every example runs as a script and writes its files into the given folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

CASES = {
    "01_balance_lqr_vs_pfl.py": ["balance_rho.png", "balance_lqr.npz", "balance_pfl.npz"],
    "02_custom_controller.py": ["custom_controller.png"],
    "03_annulus_task.py": ["annulus_overlay.png", "annulus_pfl.gif"],
    "04_custom_robot_and_camera.py": ["my_robot.toml", "custom_robot_annulus.png"],
    "05_gym_env.py": ["gym_balance_episode.png", "gym_balance_frame.png", "gym_servo.gif"],
    "06_jitted_controller.py": ["jitted_controller.png"],
    "07_rendered_camera.py": ["landmark_view.png"],
    "08_ppo_balance.py": ["ppo_balance.json", "ppo_balance.png"],
}
#: Extra environment and a timeout sized for a cold compile on a loaded 2-core machine
#: (the vector environment's kernels compile once, about a minute or two).
SMOKE = {"08_ppo_balance.py": ({"WIPSERVO_EXAMPLE_SMOKE": "1"}, 900)}


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES)
    readme = (EXAMPLES / "README.md").read_text()
    assert all(name in readme for name in CASES)


@pytest.mark.parametrize("script", sorted(CASES))
def test_example_runs(script, tmp_path):
    out = tmp_path / "out"
    if script == "08_ppo_balance.py":
        pytest.importorskip("stable_baselines3")
    # the limit leaves room for a cold compile of the closed loop (about 45 s of CPU) on a
    # loaded 2-core runner: a stuck example, not a slow machine, should fail here
    extra, timeout = SMOKE.get(script, ({}, 900))
    env = {**os.environ, "MPLBACKEND": "Agg", **extra}
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr
    for name in CASES[script]:
        f = out / name
        assert f.is_file() and f.stat().st_size > 0, f"{script} did not write {name}"
    assert not (tmp_path / "example_output").exists()
    assert proc.stdout.strip()

"""A missing optional dependency is the user's to fix: exit 2 with one line naming the
package and the ``pip install 'wipservo[EXTRA]'`` line (never exit 3).

A missing module is simulated with ``sys.modules[name] = None`` in a subprocess (an
import of it then raises ``ModuleNotFoundError``, as when it is not installed).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wipservo._optional import EXTRAS, MissingDependencyError, require

CLI = "import sys; {hide}; from wipservo.cli.main import main; sys.argv = {argv!r}; main()"
LIB = "import sys; {hide}\n{code}"


def _hide(*mods: str) -> str:
    return "; ".join(f"sys.modules[{m!r}] = None" for m in mods)


def _run(src: str, tmp_path: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", src], capture_output=True, text=True,
                          cwd=tmp_path, check=False, timeout=600, env=env)


def _one_line(r: subprocess.CompletedProcess, package: str, extra: str) -> str:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1, r.stderr
    assert package in lines[0] and f"pip install 'wipservo[{extra}]'" in lines[0], lines[0]
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    return lines[0]


def test_detect_without_opencv_exits_2(tmp_path):
    from PIL import Image

    Image.new("L", (64, 48), 200).save(tmp_path / "img.png")
    r = _run(CLI.format(hide=_hide("cv2"), argv=["wipservo", "detect", "img.png"]), tmp_path)
    _one_line(r, "opencv-python-headless", "vision")


def test_reproduce_extended_without_mujoco_exits_2(tmp_path):
    r = _run(CLI.format(hide=_hide("mujoco"), argv=["wipservo", "reproduce", "--extended",
                                                     "--quick", "--out", "o"]), tmp_path)
    assert "mujoco" in _one_line(r, "mujoco", "mujoco")


def test_reproduce_screenshots_without_playwright_exits_2(tmp_path):
    r = _run(CLI.format(hide=_hide("playwright", "playwright.sync_api"),
                        argv=["wipservo", "reproduce", "--screenshots", "--out", "o"]),
             tmp_path)
    _one_line(r, "playwright", "report")


@pytest.mark.parametrize(("mods", "flags", "package", "extra"), [
    (("dask", "dask.distributed", "distributed"), ["--scheduler", "dask"], "dask", "dask"),
    (("pyarrow",), ["--export", "parquet"], "pyarrow", "data"),
    (("pandas",), ["--export", "parquet"], "pandas", "data"),
])
def test_study_flags_without_their_package_exit_2_before_running(tmp_path, mods, flags,
                                                                 package, extra):
    argv = ["wipservo", "study", "--scenario", "balance", "--plant", "pfl", "--runs", "2",
            "--out", "o", *flags]
    r = _run(CLI.format(hide=_hide(*mods), argv=argv), tmp_path)
    _one_line(r, package, extra)
    assert not (tmp_path / "o" / "runs.sqlite").exists()  # refused before any run


def test_animate_mp4_without_ffmpeg_exits_2(tmp_path):
    import os

    code = ("import numpy as np\nfrom wipservo.sim.result import SimResult\n"
            "n = 5\nSimResult('completed', '', np.linspace(0, 1, n), np.zeros((n, 9)), "
            "np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))).save('run.npz')\n"
            "from wipservo.cli.main import main\n"
            "sys.argv = ['wipservo', 'animate', 'run.npz', '--out', 'a.mp4']\nmain()")
    env = {**os.environ, "PATH": str(tmp_path)}  # no system ffmpeg either
    r = _run(LIB.format(hide=_hide("imageio_ffmpeg"), code=code), tmp_path, env=env)
    _one_line(r, "imageio-ffmpeg", "video")
    assert not (tmp_path / "a.mp4").exists()


@pytest.mark.parametrize(("mod", "code", "package", "extra"), [
    ("gymnasium", "import wipservo.envs", "gymnasium", "gym"),
    ("control", "from wipservo import WIPParams\nfrom wipservo.dynamics import linearize_ss\n"
                "linearize_ss(WIPParams.preset('segway_rmp200'))", "control", "control"),
    ("pandas", "import numpy as np\nfrom wipservo.sim.result import SimResult\n"
               "SimResult('completed', '', np.zeros(1), np.zeros((1, 9)), np.zeros((1, 2)), "
               "np.zeros((1, 2)), np.zeros((1, 2))).to_dataframe()", "pandas", "data"),
    ("cv2", "import numpy as np\nfrom wipservo.vision.detect import find_blobs\n"
            "find_blobs(np.zeros((4, 4)))", "opencv-python-headless", "vision"),
    ("playwright", "from wipservo.experiments.report_check import check_report\n"
                   "check_report('x.html')", "playwright", "report"),
])
def test_library_calls_raise_missing_dependency(tmp_path, mod, code, package, extra):
    src = LIB.format(hide=_hide(mod, f"{mod}.sync_api"), code="try:\n    " + code.replace(
        "\n", "\n    ") + "\nexcept ImportError as e:\n    print(type(e).__name__, '|', e)")
    r = _run(src, tmp_path)
    assert r.returncode == 0, r.stderr
    name, msg = r.stdout.strip().split(" | ")
    assert name == "MissingDependencyError"
    assert package in msg and f"pip install 'wipservo[{extra}]'" in msg


def test_require_names_every_extra_declared_in_pyproject():
    import tomllib

    root = Path(__file__).resolve().parents[1]
    extras = tomllib.loads((root / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for module, (package, extra) in EXTRAS.items():
        assert any(d.split(">")[0].split("[")[0] == package.split("[")[0]
                   for d in extras[extra]), (module, extra)
        assert any(d.split(">")[0].split("[")[0] == package.split("[")[0]
                   for d in extras["test"]), (module, "test")
    with pytest.raises(MissingDependencyError, match="not installed"):
        require("wipservo_no_such_module", "a test")
    assert require("numpy").__name__ == "numpy"

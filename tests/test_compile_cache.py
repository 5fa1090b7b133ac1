"""The compiled kernels' on-disk cache (issue 23, item 1): its key covers every source
of the package, and every damage to it is rebuilt with one log line.

Every case runs in a subprocess with ``NUMBA_CACHE_DIR`` in a temporary folder. The
damage cases use two tiny kernels with the verified cache
(:func:`wipservo.sim._cache.checked`): one cold compile, whose good files are copied
for each case. The stale-key case edits a constants-only module (``sim/layout.py``) in
a temporary copy of the package and compares the compiled camera against the same
function run interpreted (which never caches).
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import wipservo

_TINY = '''
import math
from numba import njit
from wipservo.sim._cache import checked


def f(x):
    return math.sin(x) + 1.0


def g(x):
    return math.cos(x) * 3.0


f = checked(njit(cache=True)(f))
g = checked(njit(cache=True)(g))
'''

_RUN_TINY = ("import sys; sys.path.insert(0, sys.argv[1])\n"
             "import tiny\nprint(tiny.f(0.5), tiny.g(0.5))\n")
_EXPECTED = f"{__import__('math').sin(0.5) + 1.0} {__import__('math').cos(0.5) * 3.0}"


def _run(code: str, *args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                          text=True, env=env, timeout=600, check=False)


@pytest.fixture(scope="module")
def tiny_cache(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A module with two tiny kernels and its good cache (one cold compile)."""
    src = tmp_path_factory.mktemp("tiny")
    (src / "tiny.py").write_text(_TINY)
    cache = src / "good"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    r = _run(_RUN_TINY, str(src), env=env)
    assert r.returncode == 0 and r.stdout.strip() == _EXPECTED, r.stderr
    assert not r.stderr.strip(), r.stderr
    return src, cache


def _files(cache: Path, fn: str, suffix: str) -> list[Path]:
    return sorted(p for p in cache.rglob(f"tiny.{fn}-*{suffix}"))


def _truncate(cache: Path) -> None:
    p = _files(cache, "f", ".nbc")[0]
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip(cache: Path) -> None:
    p = _files(cache, "f", ".nbc")[0]
    b = bytearray(p.read_bytes())
    mid = len(b) // 2
    for i in range(mid, min(len(b), mid + 64)):
        b[i] ^= 0xFF
    p.write_bytes(bytes(b))


def _swap(cache: Path) -> None:
    """f's data file replaced by g's (the same signature: it would load and run g)."""
    shutil.copyfile(_files(cache, "g", ".nbc")[0], _files(cache, "f", ".nbc")[0])


def _foreign_version(cache: Path) -> None:
    """f's index as another numba version writes it (its own pickle layout)."""
    p = _files(cache, "f", ".nbi")[0]
    p.write_bytes(pickle.dumps("0.1.0-foreign") + b"\x80\x05not the format it knows")


def _index_garbage(cache: Path) -> None:
    p = _files(cache, "f", ".nbi")[0]
    p.write_bytes(p.read_bytes()[:7])


def _no_checksum(cache: Path) -> None:
    _files(cache, "f", ".sha256")[0].unlink()


DAMAGE = {"truncated": _truncate, "bit-flipped": _flip, "swapped": _swap,
          "foreign-version": _foreign_version, "index-truncated": _index_garbage,
          "checksum-missing": _no_checksum}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_damaged_cache_is_rebuilt_with_one_warning(case: str, tiny_cache, tmp_path) -> None:
    src, good = tiny_cache
    cache = tmp_path / "cache"
    shutil.copytree(good, cache)
    DAMAGE[case](cache)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    r = _run(_RUN_TINY, str(src), env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == _EXPECTED  # f's own result: not g's, not garbage
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "cache" in lines[0] and "rebuilding" in lines[0] and " f " in lines[0] + " "
    again = _run(_RUN_TINY, str(src), env=env)  # rebuilt and saved: clean from now on
    assert again.returncode == 0 and again.stdout.strip() == _EXPECTED
    assert not again.stderr.strip(), again.stderr


def test_the_key_covers_every_source_of_the_package(tmp_path: Path) -> None:
    """Editing any module (a constants-only one included) changes the digest; a copy of
    the package gives the same one (the key has the relative paths, not the place)."""
    from wipservo.sim import _cache

    root = Path(wipservo.__file__).parent
    copy = tmp_path / "wipservo"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("__pycache__"))
    base = _cache.dependency_digest(copy)
    assert base == _cache.dependency_digest(root)
    for rel in ("sim/layout.py", "params/robot.py", "dynamics/state.py",
                "vision/render.py", "control/servo.py", "cli/main.py"):
        p = copy / rel
        text = p.read_text()
        p.write_text(text + "\n# edited\n")
        assert _cache.dependency_digest(copy) != base, rel
        p.write_text(text)
    assert _cache.dependency_digest(copy) == base
    (copy / "sim" / "new_constants.py").write_text("X = 1\n")
    assert _cache.dependency_digest(copy) != base


_CAMERA = '''
import json, math, sys
import numpy as np
from wipservo.params import CameraParams, ImageParams, LandmarkParams, WIPParams
from wipservo.sim import imaging, layout as lay, packers as pk
from wipservo.sim.episode import init_state
from wipservo.sim.visual import VisualServoSource
from wipservo.sim._jit import render_frame_kernel

robot = WIPParams.segway_rmp200()
cam = CameraParams(focal_px=60.0, width_px=40, height_px=30, mount_height=0.45)
lm = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2)
image = ImageParams(model="rendered", exposure=0.0, shot_noise=False, read_noise=0.0,
                    supersample=2)
src = VisualServoSource(lambda m: None, cam, lm, robot, image=image)
P = np.zeros(lay.p_size(0))
I = np.zeros(lay.N_I, dtype=np.int64)
pk.pack_visual(src, P, I, pk.pack_context())
X = init_state(P, I, np.array([0.0, -1.5, math.pi / 2, 0.1, 0, 0, 0, 0, 0]), 1)
a = np.zeros((30, 40))
render_frame_kernel(P, X, a, False)
b = np.zeros((30, 40))
imaging.render_frame(P, X, b, False)  # the same function interpreted
print(json.dumps({"same": bool(np.array_equal(a, b)), "contrast": float(a.max() - a.min()),
                  "axle": lay.P_AXLE, "mount": lay.P_MOUNT}))
'''


@pytest.mark.slow
def test_edited_layout_recompiles_and_gives_the_interpreted_numbers(tmp_path: Path) -> None:
    """Swap two field declarations of ``sim/layout.py`` (the offsets of axle and mount
    height, both read by the renderer) in a copy of the package: the compiled camera is
    rebuilt and matches the interpreted one bit for bit (a stale kernel would read the
    mount height as the axle height)."""
    pkg = tmp_path / "pkg"
    shutil.copytree(Path(wipservo.__file__).parent, pkg / "wipservo",
                    ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(pkg)}

    def run() -> dict:
        r = _run(_CAMERA, env=env)
        assert r.returncode == 0, r.stderr
        assert not r.stderr.strip(), r.stderr
        return json.loads(r.stdout)

    first = run()
    assert first["same"] and first["contrast"] > 0.1, first
    index = sorted(cache.rglob("_jit.render_frame_kernel-*.nbi"))
    assert len(index) == 1
    stamp = index[0].read_bytes()
    layout = pkg / "wipservo" / "sim" / "layout.py"
    lines = layout.read_text().splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("P_AXLE = "))
    j = next(k for k, ln in enumerate(lines) if ln.startswith("P_MOUNT = "))
    lines[i], lines[j] = lines[j], lines[i]
    layout.write_text("".join(lines))
    second = run()
    assert (second["axle"], second["mount"]) == (first["mount"], first["axle"])
    assert second["same"], "a stale kernel: the compiled camera differs from the interpreted"
    assert index[0].read_bytes() != stamp, "the kernel was not rebuilt"

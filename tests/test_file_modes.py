"""Output files get the mode the user's umask gives, ``0o666 & ~umask``, for every kind of
writer: text/JSON, .npz, figures, CSV (the run's and the characterization's), Parquet,
GIF and MP4 animations, PNG images, the SQLite run store (with its -wal and -shm files).

Each umask runs in a subprocess, so the test process's umask is left alone; the
subprocess also changes its umask after importing the package (the mask is read when a
file is written, not only at import).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = r'''
import json, os, sys
from pathlib import Path
first, later, out = int(sys.argv[1], 8), int(sys.argv[2], 8), Path(sys.argv[3])
os.umask(first)
import numpy as np
from wipservo import _atomic
from wipservo._atomic import atomic_path, save_figure, save_npz, write_json, write_text
os.umask(later)  # a umask set after the import counts
from matplotlib.figure import Figure
from PIL import Image

from wipservo.experiments.store import RunStore
from wipservo.sim.result import SimResult
from wipservo.viz.animate import _write_gif

write_text(out / "report.html", "<html></html>")
write_json(out / "metrics.json", {"a": 1})
save_npz(out / "run.npz", x=np.zeros(3))
fig = Figure(figsize=(2, 2)); fig.add_subplot().plot([0, 1], [1, 0])
save_figure(fig, out / "fig.png", dpi=50)
save_figure(fig, out / "fig.svg")
with atomic_path(out / "characterize.csv") as tmp, open(tmp, "w", newline="") as fh:
    fh.write("a,b\n1,2\n")
n = 5
res = SimResult("completed", "", np.linspace(0, 1, n), np.zeros((n, 9)), np.zeros((n, 2)),
                np.zeros((n, 2)), np.zeros((n, 2)))
res.to_csv(out / "run.csv")
res.save(out / "run2.npz")
_write_gif([Image.new("P", (8, 8)), Image.new("P", (8, 8), 3)], out / "a.gif", 5)
import pandas as pd
from wipservo.experiments.study import write_parquet
write_parquet(pd.DataFrame({"a": [1, 2]}), out / "runs.parquet")
modes = {}
store = RunStore(out / "runs.sqlite", {"n": 1})
store.add([{"index": 0, "seed": 1, "status": "done", "outcome": "success",
            "success": True}])
for p in sorted(out.iterdir()):  # -wal and -shm exist while the store is open
    modes[p.name] = os.stat(p).st_mode & 0o777
store.close()
modes["runs.sqlite (closed)"] = os.stat(out / "runs.sqlite").st_mode & 0o777
modes["umask seen"] = _atomic.current_umask()
print(json.dumps(modes))
'''


def _modes(tmp_path: Path, first: int, later: int) -> dict[str, int]:
    out = tmp_path / f"{later:03o}"
    out.mkdir()
    r = subprocess.run([sys.executable, "-c", SCRIPT, f"{first:o}", f"{later:o}", str(out)],
                       capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002], ids=["022", "077", "002"])
def test_every_writer_honours_the_umask(tmp_path, mask):
    modes = _modes(tmp_path, 0o027 if mask != 0o027 else 0o022, mask)
    assert modes.pop("umask seen") == mask
    expected = 0o666 & ~mask
    for kind in ("report.html", "metrics.json", "run.npz", "fig.png", "fig.svg",
                 "characterize.csv", "run.csv", "run2.npz", "a.gif", "runs.parquet",
                 "runs.sqlite", "runs.sqlite-wal", "runs.sqlite-shm", "runs.sqlite (closed)"):
        assert kind in modes, (kind, sorted(modes))
    wrong = {k: oct(v) for k, v in modes.items() if v != expected}
    assert not wrong, f"umask {mask:03o}: expected {expected:o}, got {wrong}"
    assert not [k for k in modes if k.startswith(".")]  # no temporary file left


def test_mp4_and_screenshot_modes(tmp_path):
    """The two writers that hand the temporary path to another program (ffmpeg)."""
    pytest.importorskip("imageio_ffmpeg")
    script = r'''
import os, sys
os.umask(0o022)
import numpy as np
from wipservo.sim.result import SimResult
from wipservo.viz.animate import animate_run
n = 11
res = SimResult("completed", "", np.linspace(0, 1, n), np.zeros((n, 9)), np.zeros((n, 2)),
                np.zeros((n, 2)), np.zeros((n, 2)))
p = animate_run(res, sys.argv[1], fps=4, dpi=30)
print(oct(os.stat(p).st_mode & 0o777))
'''
    r = subprocess.run([sys.executable, "-c", script, str(tmp_path / "a.mp4")],
                       capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "0o644"


def test_current_umask_matches_the_kernel():
    from wipservo._atomic import current_umask, file_mode

    shell = subprocess.run(["sh", "-c", "umask"], capture_output=True, text=True, check=True)
    mask = int(shell.stdout.strip(), 8)  # the shell inherits this process's umask
    assert current_umask() == mask
    assert file_mode() == 0o666 & ~mask

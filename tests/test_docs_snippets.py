"""Every command line and Python snippet of the README and the docs runs.

Extracted: the ```bash and ```python blocks of README.md, docs/**/*.md and examples/README.md
(one test per command line, id ``file:line``), the full ``wipservo ...`` / ``python tools/...``
commands in inline code, and every inline ``--set TABLE.KEY=VALUE`` (it must be accepted by the
scenario its table belongs to). The tutorials' ``exec="on"`` blocks run in the docs build
(``mkdocs build --strict`` in .ci/run) instead.

Commands run through the test venv (``wipservo``, ``python`` and ``.venv/bin/...`` resolve to
it), in order, in one scratch folder per document (a later line may read an earlier line's
output). Long commands are shortened by the explicit :data:`SHORTEN` rules (fewer runs, a
shorter duration, 2 x 2 grids, ``--quick``); a shortened annulus run may end ``timeout`` (exit
1), every other command must exit 0. :data:`SKIP` names the lines not run and why;
:data:`KNOWN_FAILURES` the lines that fail today, with their issue (strict xfail: they must
be fixed to pass, and then fail here until removed from the list).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DOCS = ["README.md", "examples/README.md",
        *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("**/*.md"))]
TIMEOUT = 600

#: (regex, replacement) applied in order to every command line before it runs.
SHORTEN: list[tuple[str, str]] = [
    (r"--runs \d+", "--runs 4"),
    (r"--jobs 8", "--jobs 2"),
    (r"^(wipservo study (?!.*--runs).*)$", r"\1 --runs 4"),
    (r"(--grid \S+=[-\d.]+:[-\d.]+):\d+", r"\1:2"),
    (r"^(wipservo reproduce)(?!.*--quick)(.*)$", r"\1 --quick\2"),
    (r"^(wipservo characterize)(?!.*--quick)(.*)$", r"\1 --quick\2"),
    # annulus runs: 5 s of the task (the shortened run ends "timeout", exit 1)
    (r"^(wipservo run (?:--scenario annulus|scenarios/annulus).*)$",
     r"\1 --set task.duration=5"),
    (r"^(wipservo (?:study|sweep) (?:--scenario annulus\b|annulus\b|scenarios/studies/).*)$",
     r"\1 --set task.duration=5"),
]

#: "file:line" or a regex of the command -> why it is not run.
SKIP: dict[str, str] = {
    r"^python3 -m venv ": "creates and installs a venv: .ci/run does exactly this",
    r"^(\.venv/bin/)?pip install ": "installs the package or extras: the test venv has them",
    r"-m pytest": "the test suite itself",
    r"^wipservo reproduce.*--extended": "the MuJoCo and rendered extensions take "
    "minutes; tests/test_rendered_task.py and tests/test_mujoco_plant.py run their parts",
    r"^wipservo detect photo\.png": "needs the user's photo; tests/test_detect_cli.py runs "
    "detect on rendered images",
    r"^python tools/mujoco_sweeps\.py": "the 6-minute sweep tool; tests/test_mujoco_plant.py "
    "checks its plant",
    r"^python tools/verify_guard\.py": "2,000 starts per plant (minutes); "
    "tests/test_servo_properties.py runs the same checks on fewer starts",
    r"^python tools/update_readme\.py": "rewrites README.md in place",
    r"^python benchmarks/": "benchmarks: timings, minutes",
    r"^python examples/": "tests/test_examples.py runs every example script",
    r"--address tcp://": "needs a running Dask scheduler",
    r"--scheduler dask": "starts a Dask LocalCluster (slow); tests/test_study_store.py runs it",
    r"^(\.venv/bin/)?mkdocs ": ".ci/run builds the documentation (mkdocs build --strict)",
    "docs/index.md:18": "the same command as README.md:24 (wipservo reproduce, run --quick)",
}

#: "file:line" -> reason: fails today (strict xfail, names the issue).
KNOWN_FAILURES: dict[str, str] = {}


@dataclass(frozen=True)
class Snippet:
    doc: str
    line: int
    kind: str           # "bash", "python", "set"
    code: str
    prelude: str = ""   # shell assignments earlier in the same block

    @property
    def id(self) -> str:
        return f"{self.doc}:{self.line}"


def _bash_commands(doc: str, start: int, body: str) -> list[Snippet]:
    out, prelude = [], []
    lines = body.split("\n")
    i = 0
    while i < len(lines):
        n0, cmd = i, lines[i]
        while cmd.rstrip().endswith("\\") and i + 1 < len(lines):
            i += 1
            cmd = cmd.rstrip()[:-1] + " " + lines[i].strip()
        i += 1
        cmd = re.sub(r"\s+#\s.*$", "", cmd).strip()
        if not cmd or cmd.startswith("#"):
            continue
        if re.match(r"^[A-Z_]+=", cmd):
            prelude.append(cmd)
            continue
        for part in cmd.split(" && "):
            out.append(Snippet(doc, start + n0, "bash", " ".join(part.split()),
                               "\n".join(prelude)))
    return out


def collect() -> list[Snippet]:
    snippets: list[Snippet] = []
    for doc in DOCS:
        text = (ROOT / doc).read_text(encoding="utf-8")
        blocks = list(re.finditer(r"^```(\w*)([^\n]*)\n(.*?)^```", text, re.S | re.M))
        for m in blocks:
            start = text[:m.start()].count("\n") + 2
            if m.group(1) == "bash":
                snippets += _bash_commands(doc, start, m.group(3))
            elif m.group(1) == "python" and "exec=" not in m.group(2):
                snippets.append(Snippet(doc, start, "python", m.group(3)))
        prose = re.sub(r"^```.*?^```", lambda m: "\n" * m.group(0).count("\n"), text,
                       flags=re.S | re.M)
        for m in re.finditer(r"`([^`\n]+)`", prose):
            code, line = m.group(1), prose[:m.start()].count("\n") + 1
            if re.match(r"^(wipservo [a-z]+|python tools/\S+) [^A-Z.]*[a-z0-9]$", code) \
                    and "..." not in code and not re.search(r"\b[A-Z]{3,}\b", code):
                snippets.append(Snippet(doc, line, "bash", code))
            sets = re.findall(r"--set ([a-z_.]+=[^\s`]+)", code)
            if sets:  # the --set flags of one span run together
                snippets.append(Snippet(doc, line, "set", " ".join(sets)))
    seen: set[tuple[str, str]] = set()
    unique = []
    for s in snippets:  # an inline --set repeated in one document runs once
        if s.kind == "set" and (s.doc, s.code) in seen:
            continue
        seen.add((s.doc, s.code))
        unique.append(s)
    return unique


SNIPPETS = collect()


def _shorten(cmd: str) -> str:
    for pat, rep in SHORTEN:
        cmd = re.sub(pat, rep, cmd)
    return cmd


def _skip_reason(s: Snippet) -> str | None:
    code = re.sub(r"^\.venv/bin/", "", s.code)
    for key, why in SKIP.items():
        if key == s.id or (not re.match(r"^[\w/.-]+\.md:\d+$", key)
                           and (re.search(key, s.code) or re.search(key, code))):
            return why
    return None


def _params(kind: str) -> list:
    out = []
    for s in SNIPPETS:
        if s.kind != kind:
            continue
        marks = []
        if s.id in KNOWN_FAILURES:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[s.id]))
        out.append(pytest.param(s, id=f"{s.id} {s.code[:60]}", marks=marks))
    return out


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """One scratch folder per document, shared by its snippets in order."""
    base = tmp_path_factory.mktemp("snippets")
    return {doc: base / doc.replace("/", "_") for doc in DOCS}


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    return env


def test_extraction_finds_the_documented_lines():
    ids = {s.code for s in SNIPPETS}
    assert "wipservo run --scenario annulus --plant lqr --json" in ids
    assert "cmp full/runs.csv killed/runs.csv" in ids
    assert any(s.kind == "python" and s.doc == "README.md" for s in SNIPPETS)
    assert any(s.kind == "set" and s.code == "servo.radius_margin=0.5" for s in SNIPPETS)
    assert _shorten("wipservo study --scenario annulus --runs 10000 --jobs 8 --out big") == (
        "wipservo study --scenario annulus --runs 4 --jobs 2 --out big --set task.duration=5")
    assert _shorten("wipservo sweep balance --grid a.b=0:0.6:13") == (
        "wipservo sweep balance --grid a.b=0:0.6:2")


def _run_in_process(cmd: str, prelude: str, cwd: Path) -> tuple[int, str] | None:
    """A plain ``wipservo ...`` line through the click command in this process (no
    interpreter start and no numba cache load per line); None for other lines."""
    if not cmd.startswith("wipservo ") or re.search(r"[|;<>`]|\$\(", cmd):
        return None
    env = {}
    for line in prelude.splitlines():
        k, v = line.split("=", 1)
        env[k] = " ".join(shlex.split(v))
    for k, v in env.items():
        cmd = cmd.replace(f"${k}", v)
    if "$" in cmd:
        return None
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    old = Path.cwd()
    os.chdir(cwd)
    try:
        res = CliRunner().invoke(cli, shlex.split(cmd)[1:], env={"MPLBACKEND": "Agg"})
    finally:
        os.chdir(old)
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.output


@pytest.mark.slow
@pytest.mark.parametrize("snippet", _params("bash"))
def test_command_line(snippet, workdirs):
    why = _skip_reason(snippet)
    if why:
        pytest.skip(why)
    cwd = workdirs[snippet.doc]
    cwd.mkdir(parents=True, exist_ok=True)
    cmd = _shorten(snippet.code)
    cmd = re.sub(r"^\.venv/bin/", "", cmd)
    cmd = re.sub(r"^python (tools|benchmarks)/", rf"python {ROOT}/\1/", cmd)
    done = _run_in_process(cmd, snippet.prelude, cwd)
    if done is None:
        script = f"set -e\n{snippet.prelude}\n{cmd}\n"
        proc = subprocess.run(["bash", "-c", script], cwd=cwd, env=_env(), capture_output=True,
                              text=True, timeout=TIMEOUT)
        done = proc.returncode, proc.stdout + proc.stderr
    rc, output = done
    shortened = cmd != snippet.code
    ok = {0, 1} if shortened and "annulus" in cmd and cmd.startswith("wipservo run") else {0}
    assert rc in ok, f"{snippet.id}: {cmd!r} exited {rc}\n{output[-3000:]}"
    if rc == 1:
        assert "timeout" in output, output


@pytest.mark.slow
@pytest.mark.parametrize("snippet", _params("python"))
def test_python_snippet(snippet, tmp_path):
    proc = subprocess.run([sys.executable, "-c", snippet.code], cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{snippet.id}\n{proc.stderr[-3000:]}"


@pytest.mark.slow
@pytest.mark.parametrize("snippet", _params("set"))
def test_inline_set_is_accepted(snippet, tmp_path):
    """``--set TABLE.KEY=VALUE`` from the prose is accepted by a scenario with that table
    (0.2 s of the run: only the key's validation and the start are exercised)."""
    sets = snippet.code.split()
    tables = {s.split("=", 1)[0].rsplit(".", 1)[0] for s in sets}
    scenario = "balance" if "options" in tables else "annulus"
    dur = "options.duration=0.2" if scenario == "balance" else "task.duration=0.2"
    # the MuJoCo plant and camera need a balancing robot
    plant = "lqr" if scenario == "balance" or any(
        f"{t}." in snippet.code for t in ("plant", "sensors", "actuators", "disturbance",
                                          "mismatch")) else "kinematic"
    if "mujoco" in snippet.code:
        pytest.importorskip("mujoco")
    args = ["run", "--scenario", scenario, "--plant", plant,
            *(a for s in sets for a in ("--set", s)), "--set", dur, "--json"]
    proc = subprocess.run([str(BIN / "wipservo"), *args], cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode in (0, 1), f"{shlex.join(args)}: {proc.stderr}"

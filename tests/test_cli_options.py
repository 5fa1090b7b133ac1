"""One grammar, one help text and one validation per option across every command
(issue 19 item 4, issue 23 items 6 and 8).

The per-option bad-value cases are generated from the command tree: every command that
takes an option of :data:`BAD_VALUES` gets a case per bad value, so a new command is
covered automatically; an option that takes a value and is neither in
:data:`BAD_VALUES` nor in :data:`CHECKED_ELSEWHERE` fails
:func:`test_every_value_option_is_classified`.
"""

from __future__ import annotations

import ast
import errno
import math
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from wipservo._optional import MissingDependencyError
from wipservo.cli import _errors, _options
from wipservo.cli.main import cli
from wipservo.errors import InputError, InputFileError
from wipservo.experiments.outdir import FolderLockedError
from wipservo.experiments.store import StoreMismatchError

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "wipservo"


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args))


def _one_line(res) -> str:
    assert "Traceback" not in res.output, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    return lines[0]


# bad values of every validated option (each must be refused wherever the option is)
BAD_VALUES: dict[str, tuple[str, ...]] = {
    "--jobs": ("0", "-1", "4097", "two", "1.5"),
    "--seed": ("-1", str(2**64), "1.5", "x"),
    "--theta-tol": ("inf", "-inf", "nan", "-0.1", "3.2", "x"),
    "--runs": ("0", "-3", "10000001", "1e3"),
    "--runs-per-point": ("0", "-1", "10000001"),
    "--worst": ("-1", "x"),
    "--chunk-size": ("0", "-1"),
    "--samples": ("1", "0", "100001"),
    "--fps": ("0", "121", "x"),
    "--speed": ("0", "-1", "inf", "nan"),
    "--every": ("0", "-2"),
    "--focal-px": ("0", "-5", "nan", "inf"),
    "--pitch": ("nan", "inf", "1.5708", "-2"),
    "--plant": ("xyz", "LQR"),
    "--engine": ("fast",),
    "--scheduler": ("threads",),
    "--export": ("csv",),
    "--preset": ("nope",),
    "--domain-id": ("-1", "233", "x"),
    "--mode": ("fast",),
    "--watchdog": ("0", "-1", "inf"),
    "--wait-host": ("0", "nan"),
    "--wait-robot": ("0", "-2"),
    "--v-max": ("0", "inf"),
    "--omega-max": ("0", "-1"),
    "--progress": ("-1", "nan"),
}
#: Options whose value is free text or a path, checked where it is used (their own
#: tests: test_bad_input.py), with the reason.
CHECKED_ELSEWHERE = {
    "--set": "TABLE.KEY=VALUE, by the scenario schema",
    "--perturb": "KEY=VALUE, by the study's perturbation parser",
    "--grid": "TABLE.KEY=START:STOP:N, by the sweep's grid parser",
    "--scenario": "a name or a file (resolve_scenario)",
    "--out": "a path (ensure_writable_dir / ensure_writable_file)",
    "--copy": "a path (ensure_writable_dir)",
    "--mcap": "a path (ensure_writable_file)",
    "--config": "a TOML file (read_toml and the schema)",
    "--camera": "a TOML file (camera_from_toml)",
    "--address": "tcp://HOST:PORT, by the handshake (check_address)",
    "--table": "a table name, checked by params against the declared tables",
    "--remap": "FROM=TO ROS topic names, by the robot commands' _remaps (dds_topic)",
}


def _commands() -> dict[str, click.Command]:
    return dict(sorted(cli.commands.items()))


def _value_options(cmd: click.Command) -> list[click.Option]:
    return [p for p in cmd.params if isinstance(p, click.Option) and not p.is_flag
            and p.name not in ("help",)]


def _required_args(cmd: click.Command) -> list[str]:
    """Placeholders for the command's required positional arguments (the bad option is
    refused while parsing, before the arguments are read)."""
    return ["x.npz" for p in cmd.params if isinstance(p, click.Argument) and p.required]


CASES = [(name, opt, bad) for name, cmd in _commands().items()
         for p in _value_options(cmd) for opt in p.opts if opt in BAD_VALUES
         for bad in BAD_VALUES[opt]]


def test_the_generated_table_covers_the_commands_of_the_issue() -> None:
    pairs = {(c, o) for c, o, _ in CASES}
    for pair in [("study", "--jobs"), ("sweep", "--jobs"), ("study", "--theta-tol"),
                 ("sweep", "--theta-tol"), ("sweep", "--runs-per-point"),
                 ("study", "--runs"), ("characterize", "--seed"), ("study", "--seed"),
                 ("sweep", "--seed"), ("animate", "--speed"), ("detect", "--pitch")]:
        assert pair in pairs, pair
    assert len(CASES) >= 80


@pytest.mark.parametrize("command,flag,bad", CASES,
                         ids=[f"{c}{o}={b}" for c, o, b in CASES])
def test_bad_option_value_exit_2_one_line(command: str, flag: str, bad: str) -> None:
    cmd = cli.commands[command]
    res = invoke(command, *_required_args(cmd), f"{flag}={bad}")
    assert res.exit_code == 2, (res.exit_code, res.output)
    line = _one_line(res)
    assert line.startswith("wipservo: error: "), line
    assert flag in line and repr(bad) in line, line  # the flag and the value
    assert "allowed" in line or "is not" in line, line  # and what is allowed


def test_every_value_option_is_classified() -> None:
    """A new option that takes a value is validated here or named in CHECKED_ELSEWHERE."""
    missing = [(name, p.opts[0]) for name, cmd in _commands().items()
               for p in _value_options(cmd)
               if not (set(p.opts) & (set(BAD_VALUES) | set(CHECKED_ELSEWHERE)))]
    assert not missing, missing


def test_a_shared_option_has_one_help_one_type_and_one_name_everywhere() -> None:
    seen: dict[str, list[tuple[str, click.Option]]] = {}
    for name, cmd in _commands().items():
        for p in cmd.params:
            if isinstance(p, click.Option):
                seen.setdefault(p.opts[0], []).append((name, p))
    for flag, spec in _options.HELP.items():
        uses = seen.get(flag, [])
        for name, p in uses:
            assert p.help == spec["help"], (flag, name)
            assert tuple(p.opts + p.secondary_opts) == tuple(
                d for d in spec["param_decls"] if d.startswith("-")), (flag, name)
            if "type" in spec:
                t = spec["type"]
                assert p.type is t or (isinstance(t, click.Choice)
                                       and list(p.type.choices) == list(t.choices)), flag
    for flag in ("--jobs", "--seed", "--theta-tol", "--set", "--perturb", "--json",
                 "--engine", "--no-progress"):
        assert len(seen[flag]) >= 2, flag  # really shared
    # options outside HELP that several commands take: one help text too
    for flag in ("--plant", "--scenario", "--debug"):
        helps = {p.help.split("; default")[0].split(", or both")[0] for _, p in seen[flag]}
        assert len(helps) == 1, (flag, helps)
    for name, p in seen["--out"]:
        assert p.help.startswith(("Output folder (created): ", "Output file: ")), name


def test_every_scenario_command_has_the_one_grammar() -> None:
    with_scenario = {name for name, cmd in _commands().items()
                     if any("--scenario" in getattr(p, "opts", ()) for p in cmd.params)}
    assert {"run", "study", "sweep"} <= with_scenario
    for name in with_scenario:
        cmd = cli.commands[name]
        args = [p for p in cmd.params if isinstance(p, click.Argument)]
        assert [a.name for a in args] == ["scenario_arg"], name
        assert not args[0].required
        assert "[SCENARIO]" in invoke(name, "--help").output


@pytest.mark.parametrize("command,builtin", [("run", "scenarios"), ("study", "study"),
                                             ("sweep", "study")])
def test_scenario_flag_and_positional_are_the_same(command, builtin, monkeypatch) -> None:
    """``sweep --scenario annulus`` reaches the sweep as ``sweep annulus`` does (and as
    ``run`` and ``study`` take both); a shipped file's name works either way."""
    from wipservo.experiments import scenarios, study, sweep

    seen: list[tuple] = []

    def fake(*a, **k):
        spec = a[0]
        seen.append((getattr(spec, "scenario", spec), getattr(spec, "source", None),
                     tuple(sorted(getattr(spec, "tables", k.get("base") or {})))))
        raise KeyboardInterrupt  # stop here: the arguments are what is checked

    target = {"run": (scenarios, "run_scenario"), "study": (study, "run_study"),
              "sweep": (sweep, "run_sweep")}[command]
    monkeypatch.setattr(*target, fake)
    extra = ["--grid", "task.r0=2:3:2"] if command == "sweep" else []
    for form in (["annulus"], ["--scenario", "annulus"]):
        assert invoke(command, *form, *extra).exit_code == 130
    shipped = "annulus_pfl" if command == "run" else "study_annulus_noise"
    for form in ([shipped], ["--scenario", shipped]):
        assert invoke(command, *form, *extra).exit_code == 130
    assert seen[0] == seen[1] and seen[0][0] == "annulus", seen
    assert seen[2] == seen[3] and seen[2][0] == "annulus", seen
    assert seen[2] != seen[0]  # the shipped file's tables reached the command


def test_resolve_scenario() -> None:
    r = _options.resolve_scenario
    names = ("annulus", "balance")
    assert r("annulus", None, names) == (None, "annulus")
    assert r(None, "balance", names) == (None, "balance")
    f, n = r("study_annulus_noise", None, names)
    assert n is None and f.endswith("study_annulus_noise.toml") and Path(f).is_file()
    assert r(None, "missing.toml", names) == ("missing.toml", None)  # read (and refused) later
    shipped = str(ROOT / "scenarios" / "annulus_pfl.toml")
    assert r(shipped, None, names) == (shipped, None)
    for pos, flag, word in ((None, None, "exactly one"), ("annulus", "annulus", "exactly one"),
                            ("balanse", None, "SCENARIO 'balanse'"),
                            (None, "balanse", "--scenario 'balanse'")):
        with pytest.raises(InputError, match=word):
            r(pos, flag, names)


@pytest.mark.parametrize("rule,good,bad", [
    (_options.JOBS, [1, 4096, "7"], [0, 4097, -1, "1.5", True, 2.5, "x", math.nan]),
    (_options.THETA_TOL, [0.0, math.pi, "0.1", 1], [math.inf, math.nan, -1e-12,
                                                    math.pi + 1e-9, "inf", False]),
    (_options.PITCH, [0.0, math.pi / 2 - 1e-9, -(math.pi / 2 - 1e-9)],
     [math.pi / 2, -math.pi / 2, math.nan]),
    (_options.SPEED, [1e-300, 5.0], [0.0, -1e-300, math.inf]),
    (_options.SEED, [0, 2**64 - 1, 2.0], [-1, 2**64, 0.5]),
    (_options.SAMPLES, [2, 100_000], [1, 100_001]),
])
def test_number_rules_at_their_bounds(rule, good, bad) -> None:
    for v in good:
        assert rule.check(v, "x") == pytest.approx(float(v))
    for v in bad:
        with pytest.raises(InputError, match=r"^name = .*: allowed "):
            rule.check(v, "name")


def test_number_rule_words() -> None:
    assert _options.JOBS.allowed() == "an integer in [1, 4096] (worker processes)"
    assert _options.RUNS.allowed() == "an integer in [1, 10 000 000] (runs of a study)"
    assert _options.PITCH.allowed() == "a finite number in (-pi/2, pi/2) (rad)"
    assert _options.SPEED.allowed().startswith("a finite number > 0")
    assert _options.SEED.allowed() == "an integer in [0, 2^64 - 1]"


# the same setting read from a file: the flag's own rule (0 is not "unset")
FILE_CASES = [
    ("sweep", '[sweep]\njobs = 0\n', "[sweep] jobs = 0"),
    ("sweep", '[sweep]\nruns_per_point = 0\n', "[sweep] runs_per_point = 0"),
    ("sweep", '[sweep]\ntheta_tol = inf\n', "[sweep] theta_tol = inf"),
    ("sweep", '[sweep]\nseed = -1\n', "[sweep] seed = -1"),
    # a study file's [study] table is checked by the scenario schema (same bounds:
    # test_flag_rules_agree_with_the_study_schema)
    ("study", '[study]\nn_runs = 0\n', "study.n_runs = 0"),
    ("study", '[study]\njobs = 0\n', "study.jobs = 0"),
    ("study", '[study]\ntheta_tol = 4.0\n', "study.theta_tol = 4.0"),
    ("study", '[study]\nworst = -1\n', "study.worst = -1"),
]


@pytest.mark.parametrize("command,table,word", FILE_CASES)
def test_file_values_get_the_flags_validation(command, table, word, tmp_path,
                                              monkeypatch) -> None:
    from wipservo.experiments import study, sweep

    def never(*a, **k):  # pragma: no cover - reached only by a bug
        raise AssertionError("the run started")

    monkeypatch.setattr(study, "run_study", never)
    monkeypatch.setattr(sweep, "run_sweep", never)
    f = tmp_path / "s.toml"
    f.write_text('scenario = "balance"\n' + table)
    res = invoke(command, str(f), "--grid", "options.rho0=0:0.1:2") if command == "sweep" \
        else invoke(command, str(f))
    assert res.exit_code == 2, res.output
    line = _one_line(res)
    assert word in line and ("allowed" in line or "expected" in line), line


@pytest.mark.parametrize("key,rule", [("n_runs", _options.RUNS), ("seed", _options.SEED),
                                      ("jobs", _options.JOBS), ("worst", _options.WORST),
                                      ("theta_tol", _options.THETA_TOL)])
def test_flag_rules_agree_with_the_study_schema(key, rule) -> None:
    """A flag and its [study] key mean the same: the same bounds."""
    from wipservo.experiments.schema import TABLES

    f = TABLES["study"][key]
    assert (f.low, f.high, f.low_open) == (rule.low, rule.high, rule.low_open), key
    assert (f.kind == "int") == (rule.kind is int)


def test_the_plant_choices_are_the_experiments_plants() -> None:
    from wipservo.experiments.annulus import PLANTS

    assert _options.PLANTS == PLANTS
    for name in ("study", "sweep"):
        (p,) = [p for p in cli.commands[name].params if p.name == "plant"]
        assert tuple(p.type.choices) == PLANTS
    (p,) = [p for p in cli.commands["run"].params if p.name == "plant"]
    assert tuple(p.type.choices) == (*PLANTS, "both")


def test_params_config_refuses_top_level_keys_beside_a_robot_table(tmp_path) -> None:
    f = tmp_path / "robot.toml"
    f.write_text("body_mass = 3.0\n[robot]\nwheel_radius = 0.3\n")
    res = invoke("params", "--config", str(f), "--json")
    assert res.exit_code == 2
    line = _one_line(res)
    assert "body_mass" in line and "[robot]" in line, line
    import json

    f.write_text("wheel_radius = 0.3\n")  # top level only: taken
    res = invoke("params", "--config", str(f), "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["parameters"]["wheel_radius"] == 0.3
    f.write_text('scenario = "balance"\n[robot]\nwheel_radius = 0.3\n[servo]\nv0 = 1\n')
    res = invoke("params", "--config", str(f), "--json")  # a scenario file serves
    assert res.exit_code == 0 and json.loads(res.stdout)["parameters"]["wheel_radius"] == 0.3


# issue 23 item 8: which exceptions are bad input, in both settings of the switch
ERRORS = [
    # (exception, exit with the legacy switch on, exit with it off)
    (InputError("--x 1: allowed 2"), 2, 2),
    (InputFileError("f.toml: not found"), 2, 2),
    (ValueError("Axis limits cannot be NaN or Inf"), 2, 3),
    (KeyError("index"), 2, 3),
    (FileNotFoundError(errno.ENOENT, "No such file", "x.npz"), 2, 3),
    (OSError(errno.ENOSPC, "No space left on device", "out/a.npz"), 2, 2),
    (OSError(errno.ECONNREFUSED, "Connection refused"), 2, 3),
    (StoreMismatchError("--resume: the store holds a sweep"), 2, 2),
    (FolderLockedError("--out d: another study is writing there"), 2, 2),
    (MissingDependencyError("pyarrow", "--export parquet"), 2, 2),
    (RuntimeError("boom"), 3, 3),
    (TypeError("bad operand"), 3, 3),
]


@pytest.mark.parametrize("legacy", [True, False])
@pytest.mark.parametrize("exc,legacy_code,strict_code", ERRORS,
                         ids=[type(e[0]).__name__ + str(i) for i, e in enumerate(ERRORS)])
def test_exit_code_of_each_exception(exc, legacy_code, strict_code, legacy,
                                     monkeypatch) -> None:
    from wipservo.experiments import scenarios

    def boom(*a, **k):
        raise exc

    monkeypatch.setattr(scenarios, "run_scenario", boom)
    monkeypatch.setattr(_errors, "LEGACY_VALUEERROR_IS_INPUT", legacy)
    res = invoke("run", "--scenario", "balance")
    expected = legacy_code if legacy else strict_code
    assert res.exit_code == expected, (res.exit_code, res.output)
    line = _one_line(res)
    if expected == 3:
        assert line.startswith("wipservo: internal error: ") and "--debug" in line, line
    else:
        assert line.startswith("wipservo: error: ") and "--debug" not in line, line


@pytest.mark.parametrize("legacy", [True, False])
def test_usage_errors_are_exit_2_in_both_settings(legacy, monkeypatch) -> None:
    monkeypatch.setattr(_errors, "LEGACY_VALUEERROR_IS_INPUT", legacy)
    assert invoke("run", "--scenario", "balance", "--plant", "xyz").exit_code == 2
    assert invoke("sweep", "annulus", "--jobs", "0").exit_code == 2
    assert invoke("study", "--nope").exit_code == 2


def test_only_the_tools_own_errors_are_bad_input() -> None:
    assert _errors.LEGACY_VALUEERROR_IS_INPUT is False
    assert issubclass(InputError, ValueError)
    assert issubclass(InputFileError, InputError) and issubclass(InputFileError,
                                                                 FileNotFoundError)


def _imports(path: Path) -> set[str]:
    """Absolute module names ``path`` imports (function-level imports too)."""
    rel = path.relative_to(PKG.parent).with_suffix("")
    pkg = list(rel.parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = pkg[:len(pkg) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_no_import_circle_in_the_cli_and_viz_imports_no_experiments() -> None:
    mods = {".".join(p.relative_to(PKG.parent).with_suffix("").parts): p
            for p in (PKG / "cli").glob("*.py")}
    graph = {m: {d for d in _imports(p) if d in mods and d != m} for m, p in mods.items()}

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for d in graph[todo.pop()]:
                if d not in seen:
                    seen.add(d)
                    todo.append(d)
        return seen

    circles = [m for m in graph if m in reach(m)]
    assert not circles, circles
    for p in (PKG / "viz").glob("*.py"):
        bad = [m for m in _imports(p) if m.startswith(("wipservo.experiments",
                                                       "wipservo.cli"))]
        assert not bad, (p.name, bad)

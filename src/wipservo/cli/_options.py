"""The command line's shared options: each defined once, with one help text and one check.

Every command that takes an option of this module takes it under the same name, with
the same help text and the same validation (a value ``study`` refuses, ``sweep``
refuses too). A bad value is a usage error: exit 2, one line naming the flag, the value
and what is allowed. The checks are :class:`Number` parameter types; their
:meth:`Number.check` validates the same option read from a file (``[study] jobs``,
``[sweep] runs_per_point``) with the same bounds.

The scenario grammar, for every command that runs a scenario (``run``, ``study``,
``sweep``): a positional ``SCENARIO`` or ``--scenario SCENARIO`` (exactly one), each a
built-in scenario name, a shipped file's name (``wipservo scenarios`` lists them) or a
scenario TOML file (:func:`resolve_scenario`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from ._limits import MAX_RUNS, MAX_SAMPLES

__all__ = ["Number", "JOBS", "SEED", "RUNS", "RUNS_PER_POINT", "WORST", "CHUNK_SIZE",
           "THETA_TOL", "SAMPLES", "MAX_JOBS", "PLANTS", "HELP", "option", "scenario_arguments",
           "resolve_scenario", "parse_set", "parse_perturb", "store_options", "debug_option",
           "pick", "plant_option", "out_dir_option", "out_file_option", "DEBUG_HELP",
           "require_store_extras", "FPS", "SPEED", "EVERY", "FOCAL_PX", "PITCH"]

#: The plants a command line chooses from (``--plant``; ``run`` also takes ``both``): the
#: same as :data:`wipservo.experiments.annulus.PLANTS` (a test holds them equal).
PLANTS = ("kinematic", "lqr", "pfl")
#: Worker processes at most (``--jobs``).
MAX_JOBS = 4096


def _fmt(x: float) -> str:
    """A bound as the user reads it: integers grouped in thousands (``10 000 000``)."""
    if x == 2**64 - 1:
        return "2^64 - 1"
    if isinstance(x, int) and abs(x) >= 10_000:
        return f"{x:,}".replace(",", " ")
    if x == math.pi:
        return "pi"
    if x == math.pi / 2:
        return "pi/2"
    if x == -math.pi / 2:
        return "-pi/2"
    return f"{x:g}" if isinstance(x, float) else str(x)


class Number(click.ParamType):
    """A finite integer or real number within bounds; the one check of an option.

    Parameters
    ----------
    kind : type
        ``int`` or ``float``.
    low, high : float, optional
        Bounds (``None``: unbounded on that side).
    low_open, high_open : bool
        Exclude the bound itself.
    what : str
        What the number counts or measures, with its unit (``"worker processes"``,
        ``"rad"``), shown after the allowed range.
    """

    def __init__(self, kind: type, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False, high_open: bool = False, what: str = "") -> None:
        self.kind = kind
        self.low, self.high = low, high
        self.low_open, self.high_open = low_open, high_open
        self.what = what
        self.name = "integer" if kind is int else "number"

    def allowed(self) -> str:
        """What is allowed, in words: ``an integer in [1, 4096] (worker processes)``."""
        noun = "an integer" if self.kind is int else "a finite number"
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            rng = (f" in {'(' if self.low_open else '['}{_fmt(lo)}, {_fmt(hi)}"
                   f"{')' if self.high_open else ']'}")
        elif lo is not None:
            rng = f" {'>' if self.low_open else '>='} {_fmt(lo)}"
        elif hi is not None:
            rng = f" {'<' if self.high_open else '<='} {_fmt(hi)}"
        else:
            rng = ""
        return noun + rng + (f" ({self.what})" if self.what else "")

    def _parse(self, value: Any) -> int | float | None:
        """The value as a number of this kind, or ``None`` when it is not one."""
        if isinstance(value, bool):
            return None
        if self.kind is int:
            if isinstance(value, int):
                return value
            if isinstance(value, float):
                return int(value) if value.is_integer() else None
            try:
                return int(str(value).strip().replace("_", ""))
            except ValueError:
                return None
        if isinstance(value, int | float):
            return float(value)
        try:
            return float(str(value).strip())
        except ValueError:
            return None

    def _ok(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        lo, hi = self.low, self.high
        if lo is not None and (v < lo or (self.low_open and v == lo)):
            return False
        return not (hi is not None and (v > hi or (self.high_open and v == hi)))

    def check(self, value: Any, name: str) -> int | float:
        """``value`` validated (as read from a file or given in Python): the number, or
        :class:`~wipservo.errors.InputError` naming ``name``, the value and what is
        allowed."""
        v = self._parse(value)
        if v is None or not self._ok(v):
            raise InputError(f"{name} = {value!r}: allowed {self.allowed()}")
        return v

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        """Click's conversion: the number, or a usage error (exit 2) naming the flag."""
        v = self._parse(value)
        if v is None or not self._ok(v):
            self.fail(f"{value!r}; allowed {self.allowed()}", param, ctx)
        return v


JOBS = Number(int, 1, MAX_JOBS, what="worker processes")
SEED = Number(int, 0, 2**64 - 1)
RUNS = Number(int, 1, MAX_RUNS, what="runs of a study")
RUNS_PER_POINT = Number(int, 1, MAX_RUNS, what="seeded runs per grid point")
WORST = Number(int, 0, MAX_RUNS, what="worst runs saved")
CHUNK_SIZE = Number(int, 1, MAX_RUNS, what="runs per chunk")
THETA_TOL = Number(float, 0.0, math.pi, what="rad")
SAMPLES = Number(int, 2, MAX_SAMPLES, what="images per cell")
FPS = Number(int, 1, 120, what="frames per second")
SPEED = Number(float, 0.0, None, low_open=True, what="playback speed factor")
EVERY = Number(int, 1, None, what="keep every N-th record row")
FOCAL_PX = Number(float, 0.0, None, low_open=True, what="px")
PITCH = Number(float, -math.pi / 2, math.pi / 2, low_open=True, high_open=True, what="rad")

_ENGINE_HELP = ("Simulation engine: auto (compiled where the components allow), compiled "
                "(bad input if a component cannot compile) or python; default: the file's, "
                "else auto, or $WIPSERVO_ENGINE if set.")
_PLANT_HELP = ("Plant: kinematic (unicycle), lqr or pfl (the WIP balanced by the LQR or the "
               "PFL){both}; default: the scenario file's plant, else {default}.")

#: Every shared option: its names, its keyword arguments to :func:`click.option` (one
#: help text each). Commands take them with :func:`option`.
HELP: dict[str, dict[str, Any]] = {
    "--set": dict(param_decls=("--set", "sets"), multiple=True, metavar="TABLE.KEY=VALUE",
                  help="Override a scenario value, e.g. --set servo.v0=0.3 or --set "
                  "camera.image.model=rendered (repeatable); a text field takes a bare "
                  "word (--set task.theta_source=true)."),
    "--perturb": dict(param_decls=("--perturb", "perturbs"), multiple=True,
                      metavar="KEY=VALUE",
                      help="Perturbation of every run, e.g. pixel_std=0.5, "
                      "latency_frames=[0,2], gyro_bias='{dist=\"normal\",mean=0,std=0.01}' "
                      "(repeatable; a TOML value)."),
    "--seed": dict(param_decls=("--seed",), type=SEED,
                   help="Seed of every random draw, an integer in [0, 2^64 - 1]; the same "
                   "seed gives the same numbers."),
    "--jobs": dict(param_decls=("--jobs", "n_jobs"), type=JOBS,
                   help=f"Worker processes, 1 to {MAX_JOBS} (Dask workers with --scheduler "
                   "dask); results do not depend on it (default: the file's, else 1)."),
    "--engine": dict(param_decls=("--engine",), type=click.Choice(["auto", "compiled",
                                                                   "python"]),
                     help=_ENGINE_HELP),
    "--theta-tol": dict(param_decls=("--theta-tol",), type=THETA_TOL,
                        help="Annulus success: |final e_theta| at most this [rad], in [0, "
                        "pi] (default: the file's, else 0.1)."),
    "--json": dict(param_decls=("--json", "as_json"), is_flag=True,
                   help="Print the result as JSON on stdout instead of text."),
    "--no-progress": dict(param_decls=("--no-progress", "--quiet", "no_progress"),
                          is_flag=True,
                          help="No progress bar or stage lines on stderr (--quiet is the "
                          "same)."),
    "--overwrite": dict(param_decls=("--overwrite",), is_flag=True,
                        help="Replace what a previous command wrote there (an existing "
                        "output is refused otherwise; never a folder the tool did not "
                        "write)."),
    "--resume": dict(param_decls=("--resume",), is_flag=True,
                     help="Continue the killed study or sweep whose store (runs.sqlite) is "
                     "in --out; the result equals an uninterrupted run's."),
    "--scheduler": dict(param_decls=("--scheduler",),
                        type=click.Choice(["processes", "dask"]), default="processes",
                        show_default=True,
                        help="Where chunks run: local processes, or Dask (a LocalCluster "
                        "of --jobs workers, or --address)."),
    "--address": dict(param_decls=("--address",), metavar="tcp://HOST:PORT",
                      help="An existing Dask scheduler (with --scheduler dask)."),
    "--chunk-size": dict(param_decls=("--chunk-size",), type=CHUNK_SIZE,
                         help="Runs per chunk (default: about 4 chunks per worker, at most "
                         "64); results do not depend on it."),
    "--export": dict(param_decls=("--export",), multiple=True,
                     type=click.Choice(["parquet"]),
                     help="Also write the run table as runs.parquet (pyarrow)."),
}


def option(name: str, **override: Any) -> Callable[[Any], Any]:
    """The shared option ``name`` (a key of :data:`HELP`) as a click decorator.

    ``override`` may set ``default``/``show_default`` only (a command's own default); the
    names, type and help are the shared ones.
    """
    if set(override) - {"default", "show_default"}:
        raise TypeError(f"option {name}: only default and show_default may differ")
    kw = dict(HELP[name])
    decls = kw.pop("param_decls")
    kw.update(override)
    return click.option(*decls, **kw)


def plant_option(both: bool = False) -> Callable[[Any], Any]:
    """``--plant``: one of :data:`PLANTS` (and ``both``, for ``run`` only)."""
    extra = ", or both (balance scenarios: each in turn, the worst status decides)" if (
        both) else ""
    default = "each scenario's own" if both else "pfl"
    choices = list(PLANTS) + (["both"] if both else [])
    return click.option("--plant", type=click.Choice(choices),
                        help=_PLANT_HELP.format(both=extra, default=default))


def out_dir_option(writes: str, default: str | None = None) -> Callable[[Any], Any]:
    """``--out DIR``: the output folder (created; ``writes`` says what goes there)."""
    return click.option("--out", "out_dir", type=click.Path(file_okay=False),
                        default=default, show_default=default is not None,
                        help=f"Output folder (created): {writes}.")


def out_file_option(what: str) -> Callable[[Any], Any]:
    """``--out FILE``: the output file (``what`` says which and its default)."""
    return click.option("--out", "out_path", type=click.Path(dir_okay=False),
                        help=f"Output file: {what}.")


DEBUG_HELP = "Show the traceback of an error (also before the command name)."


def debug_option(f: Any) -> Any:
    """``--debug`` (also accepted before the command name)."""
    return click.option("--debug", is_flag=True, help=DEBUG_HELP)(f)


def store_options(f: Any) -> Any:
    """The run-store and scheduler flags of ``study`` and ``sweep``."""
    for name in reversed(("--resume", "--overwrite", "--scheduler", "--address",
                          "--chunk-size", "--export")):
        f = option(name)(f)
    return f


_SCENARIO_HELP = ("The scenario: a built-in name, a shipped file's name (wipservo scenarios "
                  "lists them) or a scenario TOML file; the same as the positional SCENARIO.")


def scenario_arguments(f: Any) -> Any:
    """A positional ``[SCENARIO]`` and ``--scenario SCENARIO`` (give exactly one; resolve
    them with :func:`resolve_scenario`)."""
    f = click.option("--scenario", "scenario_opt", metavar="SCENARIO",
                     help=_SCENARIO_HELP)(f)
    return click.argument("scenario_arg", metavar="[SCENARIO]", required=False)(f)


def resolve_scenario(positional: str | None, flag: str | None,
                     builtin: tuple[str, ...]) -> tuple[str | None, str | None]:
    """``(file, name)`` of a command's scenario: exactly one of them is set.

    ``positional`` and ``flag`` are the positional ``SCENARIO`` and ``--scenario``; give
    exactly one. A value in ``builtin`` (without a folder) is a built-in name; an existing
    file, or a ``.toml`` path, is a file (a missing one is reported when it is read); a
    shipped scenario or study file's name is that file.
    """
    from ._shipped import find_shipped

    if (positional is None) == (flag is None):
        raise InputError("give a SCENARIO or --scenario SCENARIO (exactly one): a name "
                         f"({', '.join(builtin)}), a shipped file's name or a TOML file")
    value = positional if positional is not None else flag
    what = "SCENARIO" if positional is not None else "--scenario"
    assert value is not None
    if value in builtin:
        return None, value
    p = Path(value)
    if p.is_file():
        return value, None
    shipped = find_shipped(value)
    if shipped is not None and shipped.kind != "example":
        return str(shipped.path), None
    if p.suffix == ".toml" or p.exists():
        return value, None
    raise InputError(f"{what} {value!r}: not a scenario; allowed: {', '.join(builtin)}, a "
                     "shipped scenario file (wipservo scenarios lists them) or a TOML file")


def parse_set(items: tuple[str, ...], scenario: str | None = None,
              allowed_tables: tuple[str, ...] | None = None) -> dict[str, dict[str, Any]]:
    """``--set table.key=value`` overrides, type-checked by the scenario schema.

    Values are TOML, except that a string field takes a bare word
    (:func:`wipservo.experiments.schema.parse_set_value`).
    """
    from ..experiments.schema import check_tables, parse_set_value, split_key

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key = item.split("=", 1)[0].strip()
        table, name = split_key(key)
        if "=" not in item or not table or not name or not all(table.split(".")):
            raise InputError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. servo.v0=0.3 "
                             "or camera.image.model=rendered")
        raw = item.split("=", 1)[1].strip()
        out.setdefault(table, {})[name] = parse_set_value(table, name, raw)
    if scenario is not None:
        check_tables(out, source="--set", scenario=scenario, allowed_tables=allowed_tables)
    return out


def parse_perturb(items: tuple[str, ...]) -> dict[str, Any]:
    """``--perturb KEY=VALUE`` flags; values are TOML (``0.5``, ``[0, 2]``, ``{dist=...}``)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--perturb {item!r}: expected KEY=VALUE, e.g. pixel_std=0.5")
        key, raw = (s.strip() for s in item.split("=", 1))
        try:
            out[key] = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            raise InputError(f"--perturb {item!r}: {raw!r} is not a TOML value (a number, "
                             "true/false, [low, high] or {dist = ...})") from None
    return out


def require_store_extras(scheduler: str | None, export: tuple[str, ...]) -> None:
    """Before any run: the optional packages ``--scheduler dask`` and ``--export parquet``
    need (exit 2 naming the pip line, not a failure after the study ran)."""
    from .._optional import require

    if scheduler == "dask":
        require("dask.distributed", "--scheduler dask")
    if "parquet" in export:
        require("pandas", "--export parquet")
        require("pyarrow", "--export parquet")


def pick(flag: Any, file_value: Any, rule: Number | None, name: str, default: Any) -> Any:
    """A setting from its flag (already checked), else from a file (checked here by the
    flag's own ``rule``, reported as ``name``), else ``default``.

    A file's 0 is a value like any other (not "unset"): ``jobs = 0`` is refused, not
    taken as 1.
    """
    if flag is not None:
        return flag
    if file_value is None:
        return default
    return rule.check(file_value, name) if rule is not None else file_value

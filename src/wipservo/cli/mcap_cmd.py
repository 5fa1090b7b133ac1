"""``wipservo mcap``: a saved run (``.npz``) as an MCAP file of ROS 2 messages; and the
helper behind ``wipservo run --mcap``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import EVERY, out_file_option

__all__ = ["mcap", "write_summary_mcap", "require_mcap", "run_files", "mcap_run_dir"]

_IMAGES_HELP = ("Also render the camera image of every frame (/camera/image, mono8) of a "
                "run with the rendered camera (camera.image.model = rendered); slow.")
_EVERY_HELP = "Keep every N-th record row (default 1: all; frames are always all kept)."


def require_mcap() -> None:
    """Bad input (exit 2) unless the ``mcap`` and ``mcap-ros2-support`` packages import."""
    try:
        import mcap  # noqa: F401
        import mcap_ros2.writer  # noqa: F401
    except ImportError:
        raise InputError("--mcap needs the mcap and mcap-ros2-support packages: "
                         "pip install 'wipservo[ros]'") from None


def mcap_run_dir(mcap_path: str | None, out_dir: str | None, images: bool = False,
                 scenario: str = "") -> Any:
    """Context manager of ``wipservo run``'s output folder: ``out_dir``, or with ``--mcap``
    alone a temporary one; checks first that the MCAP file can be written."""
    import contextlib
    import tempfile

    from .._atomic import ensure_writable_file

    if images and mcap_path is None:
        raise InputError("--mcap-images: needs --mcap FILE")
    if mcap_path is not None:
        if scenario == "pitch_correction":
            raise InputError("--mcap: scenario 'pitch_correction' records no run (static "
                             "poses); allowed with balance, constant_velocity, annulus, "
                             "feature_errors")
        require_mcap()
        ensure_writable_file(mcap_path, "--mcap")
        if out_dir is None:
            return tempfile.TemporaryDirectory(prefix="wipservo-mcap-")
    return contextlib.nullcontext(out_dir)


def _load(path: Path) -> Any:
    from ..sim.result import SimResult

    try:
        return SimResult.load(path)
    except FileNotFoundError:
        raise InputError(f"RUN_FILE {str(path)!r}: no such file") from None
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"RUN_FILE {str(path)!r}: not a run saved by wipservo run --out "
                         f"(.npz with header_json): {exc}") from None


def run_files(summary: Mapping[str, Any], out_dir: Path) -> dict[str, Path]:
    """The run records (``.npz`` of :meth:`SimResult.save`) a scenario's summary names,
    by plant (or by file stem)."""
    found: list[Path] = []

    def walk(obj: Any) -> None:
        if isinstance(obj, str) and obj.endswith(".npz"):
            found.append(out_dir / Path(obj).name)  # every scenario writes into out_dir
        elif isinstance(obj, Mapping):
            for v in obj.values():
                walk(v)
        elif isinstance(obj, list | tuple):
            for v in obj:
                walk(v)

    walk({k: summary[k] for k in ("files", "time_series") if k in summary})
    out: dict[str, Path] = {}
    for p in found:
        if p.name.endswith("_features.npz"):
            continue
        prefix = f"{summary.get('scenario', '')}_"
        out[p.stem[len(prefix):] if p.stem.startswith(prefix) else p.stem] = p
    return out


def write_summary_mcap(summary: Mapping[str, Any], out_dir: Path, target: Path,
                       images: bool = False) -> dict[str, int]:
    """Write the runs of a scenario run into ``target`` (one run: plain topics; several:
    one namespace each)."""
    from ..ros.mcap_io import write_mcap
    from ..sim.result import SimResult

    files = run_files(summary, Path(out_dir))
    if not files:
        raise InputError(f"--mcap: scenario {summary.get('scenario', '?')!r} saves no run "
                         "record to convert (balance, constant_velocity, annulus and "
                         "feature_errors do)")
    runs = {k: SimResult.load(p) for k, p in files.items()}
    return write_mcap(next(iter(runs.values())) if len(runs) == 1 else runs, target,
                      images=images)


def _namespace(path: Path) -> str:
    """A ROS name from a file's stem: letters, digits and _ (a leading digit gets run_)."""
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in path.stem) or "run"
    return f"run_{name}" if name[0].isdigit() else name


@click.command(epilog=EXIT_CODES_EPILOG)
@click.argument("run_files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@out_file_option(".mcap; default: RUN_FILE with .mcap (one run only)")
@click.option("--images", is_flag=True, help=_IMAGES_HELP)
@click.option("--every", default=1, show_default=True, type=EVERY,
              help=_EVERY_HELP)
@handle_errors
def mcap(run_files: tuple[str, ...], out_path: str | None, images: bool, every: int) -> None:
    """Convert saved runs (.npz from wipservo run --out) to MCAP with ROS 2 messages
    (tf, Imu, JointState, Odometry, cmd_vel, camera detections, servo mode): open it in
    Foxglove. Several runs go into one file, each under the namespace of its file name
    (/balance_lqr/imu ...). Topics: README, "Runs as MCAP (Foxglove)"."""
    from .._atomic import ensure_writable_file
    from ..ros.mcap_io import write_mcap

    require_mcap()
    paths = [Path(f) for f in run_files]
    if len(paths) > 1 and out_path is None:
        raise InputError("--out: required with several RUN_FILEs")
    names = [_namespace(p) for p in paths]
    if len(set(names)) != len(names):
        raise InputError(f"RUN_FILEs {', '.join(map(str, paths))}: two give the same "
                         f"namespace ({', '.join(names)}); rename one")
    target = Path(out_path) if out_path else paths[0].with_suffix(".mcap")
    ensure_writable_file(target, "--out" if out_path else "output")
    runs = {n: _load(p) for n, p in zip(names, paths, strict=True)}
    counts = write_mcap(runs[names[0]] if len(runs) == 1 else runs, target, images=images,
                        every=every)
    click.echo(f"wrote {target} ({sum(counts.values())} messages on {len(counts)} topics)")

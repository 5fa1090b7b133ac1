"""Study files: load, replay, the study TOML file."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import InputError, InputFileError
from ...params._validate import check_unknown_keys
from ...sim import SimResult
from .results import STUDY_FORMAT, runs_dataframe
from .scoring import STUDY_SCENARIOS, run_one


# --------------------------------------------------------------------------- files
class LoadedStudy(dict):
    """The content of a ``study.json`` (a dict) with :meth:`to_dataframe`."""

    def to_dataframe(self) -> Any:
        """The runs as a typed :class:`pandas.DataFrame` (:meth:`StudyResult.to_dataframe`)."""
        return runs_dataframe(self["runs"])


def load_study(study_dir: str | Path) -> LoadedStudy:
    """The content of ``study_dir/study.json`` (a dict with ``to_dataframe()``)."""
    p = Path(study_dir) / "study.json"
    if not p.is_file():
        raise InputFileError(f"{str(p)!r} not found (not a study folder)")
    data = json.loads(p.read_text())
    fmt = data.get("format")
    if fmt == "wipservo-study-1":
        raise InputError(f"{p}: a study of format 1 (wipservo before the one-loop engine, "
                         "whose noise came from another generator): its runs cannot be "
                         f"replayed by this version; re-run the study (format {STUDY_FORMAT})")
    if fmt != STUDY_FORMAT:
        raise InputError(f"{p}: not a wipservo study file (format {fmt!r})")
    return LoadedStudy(data)


def replay_run(study_dir: str | Path, index: int, engine: str | None = None) -> SimResult:
    """Re-run run ``index`` of a saved study bit for bit from its recorded values.

    Parameters
    ----------
    study_dir : path
        A folder written by :func:`run_study` (``study.json``).
    index : int
        Run index (0-based, the ``index`` column of ``runs.csv``).
    engine : str, optional
        Override the engine the run used (then the result may differ).
    """
    data = load_study(study_dir)
    rows = {r["index"]: r for r in data["runs"]}
    if index not in rows:
        raise InputError(f"index = {index!r}: out of range, allowed 0 .. {len(rows) - 1}")
    row = rows[index]
    return run_one(data["scenario"], data["plant"], row["values"], row["seed"],
                   base=data["base"], engine=engine or row.get("engine", "python"))


@dataclass
class StudySpec:
    """A study read from a TOML file (:func:`load_study_file`)."""

    scenario: str
    plant: str | None = None
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    n_runs: int | None = None
    seed: int | None = None
    perturbations: dict[str, Any] = field(default_factory=dict)
    n_jobs: int | None = None
    engine: str | None = None
    n_worst: int | None = None
    theta_tol: float | None = None
    source: str = "<flags>"

    def replace(self, **changes: Any) -> StudySpec:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


_STUDY_KEYS = {"n_runs", "seed", "perturbations", "jobs", "engine", "worst", "theta_tol"}


def load_study_file(path: str | Path) -> StudySpec:
    """Parse a scenario TOML file with a ``[study]`` table.

    ``[study]`` holds ``n_runs``, ``seed``, ``jobs``, ``engine``, ``worst``, ``theta_tol`` and a
    ``[study.perturbations]`` table; the other tables are the scenario's (as for
    ``wipservo run``). Unknown keys raise ``ValueError`` naming them.
    """
    from ..scenarios import check_document, read_toml, scenario_tables

    path = Path(path)
    data = read_toml(path, "study file")
    check_document(path, data, STUDY_SCENARIOS, ("study",))  # the one schema
    st = dict(data.get("study", {}))
    check_unknown_keys(f"{path} [study]", st, _STUDY_KEYS)
    pert = st.get("perturbations", {})
    tables = scenario_tables(data)
    plant = data.get("plant")
    if isinstance(plant, dict):  # a [plant] table: its controller word
        plant = plant.get("controller")
    return StudySpec(scenario=str(data["scenario"]), plant=plant, tables=tables,
                     n_runs=st.get("n_runs"), seed=st.get("seed"), perturbations=dict(pert),
                     n_jobs=st.get("jobs"), engine=st.get("engine"), n_worst=st.get("worst"),
                     theta_tol=st.get("theta_tol"), source=str(path))

"""Monte Carlo studies: N seeded runs of a scenario under a perturbation set (SPEC.md 7).

A study runs one scenario (``annulus``, ``balance`` or ``constant_velocity``) on one
plant ``n_runs`` times. Run ``i`` takes its randomness from the child ``i`` of
``numpy.random.SeedSequence(seed).spawn(n_runs)``: every sampled perturbation, every
mismatch factor and initial offset has its own stream below that child (keyed by its
name, so adding a perturbation does not change the values drawn for the others), and
the simulation's own seed (camera and sensor noise) is one more stream. The per-run
values are recorded exactly (``study.json``), so that :func:`replay_run` rebuilds any run
bit for bit.

Perturbations
-------------
A perturbation maps a key of :data:`PERTURBATIONS` to a value specification:

* a number or boolean: the same value in every run;
* ``[low, high]``: uniform on the interval (integers inclusive for integer keys);
* ``{dist = "uniform", low = .., high = ..}``, ``{dist = "normal", mean = .., std = ..}``
  (samples clipped into the key's allowed range, rounded for integer keys) or
  ``{dist = "choice", values = [..]}``.

The ``*_rel_std`` (parameter mismatch) and ``*0_std`` (initial spread) keys are spreads:
each run draws ``factor = 1 + std * N(0, 1)`` (clipped to [0.5, 1.5]) per affected
plant parameter, while the controllers keep the nominal model, and ``offset = std *
N(0, 1)`` per start coordinate. The concrete factors and offsets are recorded per run
(``<field>_factor``, ``<coordinate>_offset``).

Success is status ``done`` with the final angular position error within ``theta_tol``
(default 0.1 rad) for the annulus task, and ``completed`` (ran its duration without
falling or diverging) for the balance scenarios. The switched controller declares
``done`` from the range and the bearing alone, so a run whose theta estimate went wrong
(image triangulation, equations.md 5.2) can end ``done`` at the wrong place on the
circle r = r*; such a run's outcome is ``done_wrong_pose``. Each run has a ``status``
(the simulator's) and an ``outcome`` (``success`` or the reason it is not); both
breakdowns sum to ``n_runs``. The success rate comes with a Clopper-Pearson interval
(:func:`clopper_pearson`).
"""

from __future__ import annotations

from .driver import _finish_rows, _study_spec, run_jobs, run_study  # noqa: F401
from .files import _STUDY_KEYS, LoadedStudy, StudySpec, load_study, load_study_file, replay_run  # noqa: F401
from .perturb import (  # noqa: F401
           _FACTOR_CLIP,
           _GROUPS,
           _INITIAL,
           _MISMATCH_FIELDS,
           _STREAM_OF,
           PERTURBATIONS,
           _canonical,
           _check_applicable,
           _check_value,
           _Dist,
           _Key,
           _key_of,
           _parse_one,
           _perturbation_keys,
           _stream,
           _uniform,
           parse_perturbations,
           sample_run_values,
)
from .results import (  # noqa: F401
           _INT_METRICS,
           EXPORTS,
           STUDY_FORMAT,
           StudyResult,
           _short,
           _worst,
           _write_csv,
           plot_study,
           runs_dataframe,
           write_parquet,
)
from .scoring import (  # noqa: F401
           _BASE_TABLES,
           _INF,
           _PLANTS,
           _ROW_METRICS,
           _STAT_METRICS,
           ENGINES,
           STUDY_SCENARIOS,
           SUCCESS_STATUS,
           THETA_TOL,
           WRONG_POSE,
           _build,
           _describe,
           _outcome,
           _row,
           _row_head,
           clopper_pearson,
           recorded_metrics,
           run_one,
           state_metrics,
           state_row,
)

__all__ = ["STUDY_SCENARIOS", "PERTURBATIONS", "SUCCESS_STATUS", "StudySpec", "StudyResult",
           "clopper_pearson", "run_study", "run_one", "sample_run_values", "replay_run",
           "load_study", "load_study_file", "parse_perturbations", "state_metrics",
           "recorded_metrics", "state_row", "run_jobs", "runs_dataframe", "LoadedStudy",
           "EXPORTS"]


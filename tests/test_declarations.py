"""One declaration per parameter (issue 19, item 1): every declared field of every
component is reachable from TOML, ``--set``, ``--perturb`` (where perturbable) and Python
under the same name, is validated with its declared bounds everywhere, and lands in the
packed arrays of the run it configures.

The bounds are probed from outside the declaration: for each field a value just inside
and just outside each bound (and the wrong type) goes through every entry point, and
each must accept or refuse it the same way.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.errors import InputError
from wipservo.experiments.assemble import LEGACY_KEYS, assemble, values_to_tables
from wipservo.experiments.schema import (
    DECLARING,
    SCENARIO_TABLES,
    TABLES,
    check_tables,
    parse_set_value,
)
from wipservo.experiments.study import PERTURBATIONS, parse_perturbations
from wipservo.params.declare import declared

FIELDS = [(t, k, p) for t, cls in DECLARING.items() for k, p in declared(cls).items()]


def _inside(p, default=None):
    """A valid non-default value of a numeric field: 5 % off a nonzero default (other
    fields' constraints, e.g. body_height > com_height, then hold), else a quarter of
    the way into its range from the lower bound."""
    if p.kind == "int" and isinstance(default, int):
        return default + 1 if p.high is None or default + 1 <= p.high else default - 1
    if p.kind == "real" and isinstance(default, float) and default not in (0.0, math.inf):
        for x in (default * 1.05, default * 0.95):
            if p._in_range(x):
                return x
        return default * 0.5
    if p.kind == "int":
        lo = 0 if p.low is None else int(p.low)
        return lo + 1 if p.high is None or lo + 1 <= p.high else lo
    if p.kind == "real":
        lo = -1.0 if p.low is None else p.low
        hi = 1.0 if p.high is None else p.high
        return lo + 0.25 * (min(hi, lo + 1.0) - lo)
    raise AssertionError(p.kind)


def _outside(p):
    """Values each numeric declaration must refuse (beyond a bound, an open bound
    itself, the wrong type)."""
    bad = ["x", True]
    if p.low is not None:
        bad.append(p.low - (1 if p.kind == "int" else 1e-6 * max(1.0, abs(p.low))))
        if p.low_open:
            bad.append(p.low)
    if p.high is not None:
        bad.append(p.high + (1 if p.kind == "int" else 1e-6 * max(1.0, abs(p.high))))
        if p.high_open:
            bad.append(p.high)
    if p.kind == "real" and not p.inf_ok:
        bad.append(math.inf)
    return bad


def test_every_table_is_derived_from_its_declaration():
    for table, cls in DECLARING.items():
        for key, p in declared(cls).items():
            assert TABLES[table][key] is p, (table, key)
    # every component a run has is a declared table of the scenarios that run it
    for t in ("sensors", "actuators", "disturbance", "mismatch", "start", "plant"):
        for scen in ("annulus", "balance", "constant_velocity"):
            assert t in SCENARIO_TABLES[scen]


@pytest.mark.parametrize("table,key,p", FIELDS, ids=[f"{t}.{k}" for t, k, _ in FIELDS])
def test_field_reachable_and_bounded_everywhere(table, key, p):
    cls = DECLARING[table]
    # Python: the default is valid, and is the class's own
    default = getattr(cls(), key)
    if p.kind not in ("real", "int"):
        return  # words and flags: their choices are tested by the schema tests
    good = 5e-4 if (table, key) == ("sim", "dt") else _inside(p, default)
    # TOML and --set: the same table and key
    check_tables({table: {key: good}}, source="--set")
    assert parse_set_value(table, key, repr(good)) == pytest.approx(good)
    obj = cls(**{key: good})
    assert getattr(obj, key) == pytest.approx(good)
    for bad in _outside(p):
        with pytest.raises(InputError, match=key):
            check_tables({table: {key: bad}}, source="--set")
        with pytest.raises(InputError, match=key):
            cls(**{key: bad})
        if p.perturb:
            with pytest.raises(InputError, match=key):
                parse_perturbations({f"{table}.{key}": bad})
    if p.perturb:
        d = parse_perturbations({f"{table}.{key}": good})[f"{table}.{key}"]
        assert d.sample(lambda: None) == pytest.approx(good)
        assert values_to_tables({f"{table}.{key}": good}) == {table: {key: good}}
    assert default is None or default != good or p.kind == "int"


def test_legacy_perturbation_names_are_the_same_declarations():
    for old, new in LEGACY_KEYS.items():
        if old in PERTURBATIONS:
            assert PERTURBATIONS[old] == PERTURBATIONS[new], old
    with pytest.raises(InputError, match="given twice"):
        parse_perturbations({"pixel_std": 0.1, "noise.pixel_std": 0.2})


def _packed(scenario, plant, tables):
    from wipservo.sim.pack import build_episode

    b = assemble(scenario, plant, tables)
    ep = build_episode(b["plant"], b["controller"], b["reference"], b["config"],
                       sensors=b["sensors"])
    return ep, b["state0"]


#: Fields that shape the run outside the packed arrays (the start state, the run's
#: length and record, the end rules' text) or only in another mode.
_NOT_PACKED = {("sim", "seed"),  # seeds the generator state when the run starts
               ("sim", "record_every"), ("sim", "duration"), ("task", "duration"),
               ("plant", "bump_seed"), ("plant", "integrator"), ("plant", "substeps"),
               ("plant", "wheel_width"), ("plant", "torsional_friction"),
               ("plant", "rolling_friction"), ("plant", "bump_height"),
               ("plant", "bump_spacing"), ("task", "theta_source")}


def _packable():
    out = []
    for t, k, p in FIELDS:
        if (t, k) in _NOT_PACKED or p.kind not in ("real", "int", "bool"):
            continue
        out.append((t, k, p))
    return out


PACKABLE = _packable()


@pytest.mark.parametrize("table,key,p", PACKABLE, ids=[f"{t}.{k}" for t, k, _ in PACKABLE])
def test_field_lands_in_the_packed_run(table, key, p):
    """Changing one declared field through the tables changes what the run is made of:
    the packed arrays (or, for [start], the start state)."""
    scenario = "annulus"
    base = {"task": {"duration": 1.0}}
    if p.kind == "bool":
        value = not getattr(DECLARING[table](), key)
    else:
        value = _inside(p, getattr(DECLARING[table](), key))
        if getattr(DECLARING[table](), key) == value:
            value = p.high if p.high is not None and not p.high_open else value + 1
    over = {table: {key: value}}
    if table == "servo" and key in ("stop_pad",):
        over["servo"]["guard"] = "predictive"
    if table == "disturbance" and key != "push_force":
        over["disturbance"]["push_force"] = 5.0  # a push for its time, length, height
    if table == "sensors" and key == "tilt_filter_tau":
        over["sensors"]["pitch_from_gyro"] = True
    if table == "landmark" and key in ("dot_radius", "plate_size", "dot_reflectance"):
        over["camera.image"] = {"model": "rendered"}
        base["landmark"] = {"form": "spheres"}
    if table == "camera.image":
        over["camera.image"]["model"] = "rendered"
        base["landmark"] = {"form": "spheres"}
        if key == "threshold":
            over["camera.image"]["threshold"] = 100.0
    if table == "servo" and key in ("r_star", "r_min", "r_max", "radius_margin"):
        over["servo"].update({"r_min": 1.5, "r_max": 4.5, "r_star": 2.5,
                              "radius_margin": 0.0})
        over["servo"][key] = {"r_star": 3.0, "r_min": 1.0, "r_max": 5.0,
                              "radius_margin": 0.5}[key]
    if table == "servo" and key == "k_ibvs":
        over["servo"]["final"] = "B"
        base["servo"] = {"final": "B"}
    if (table, key) == ("sim", "dt"):
        over["sim"]["dt"] = 5e-4  # the periods must stay >= dt
    if table == "camera" and key in ("cx", "cy"):
        value = 380.0
        over["camera"][key] = value
    if table == "task" and key == "r0":
        over["task"]["r0"] = 3.0
    if table == "plant" and key == "friction":
        over["plant"]["friction"] = 2.0
    if table == "actuators" and key == "torque_limit":
        over["actuators"]["torque_limit"] = 50.0
    if table == "mismatch":
        over["mismatch"][key] = 1.2
    tables_a = base
    tables_b = {**base, **{t: {**base.get(t, {}), **v} for t, v in over.items()}}
    if table == "camera.image" or "camera.image" in over:
        tables_a = {**base, "camera.image": {k: v for k, v in over["camera.image"].items()
                                             if k != key}}
    plant = "lqr" if table == "controller.lqr" else "pfl"
    ep_a, s_a = _packed(scenario, plant, tables_a)
    ep_b, s_b = _packed(scenario, plant, tables_b)
    differs = (not np.array_equal(s_a, s_b)
               or any(not np.array_equal(np.asarray(a), np.asarray(b))
                      for a, b in zip(_arrays(ep_a), _arrays(ep_b), strict=True)))
    assert differs, f"{table}.{key} = {value!r} changed nothing the run is made of"


def _arrays(ep):
    return [ep.P, ep.I] + [getattr(ep, n) for n in ("X0", "X") if hasattr(ep, n)]


@pytest.mark.parametrize("table", ["sensors", "actuators", "disturbance", "mismatch", "start"])
def test_world_tables_reach_study_and_sweep_bases(table):
    """A study's or sweep's base takes every table a scenario file takes (their allowed
    tables were a hand-kept list without the world tables)."""
    from wipservo.experiments.study import run_study
    from wipservo.experiments.sweep import run_sweep

    key, p = next(iter(declared(DECLARING[table]).items()))
    value = 1.1 if table == "mismatch" else _inside(p, getattr(DECLARING[table](), key))
    base = {"options": {"duration": 0.05}, table: {key: value}}
    st = run_study("balance", "lqr", n_runs=1, seed=1, base=base, figure=False,
                   engine="python")
    assert st.runs[0]["status"] == "completed"
    sw = run_sweep("balance", "lqr", {f"{table}.{key}": [value]},
                   base={"options": {"duration": 0.05}}, figure=False, engine="python")
    assert sw.runs[0]["status"] == "completed"

"""The streaming passivity monitor (:class:`amplifier.passivity.Monitor`).

- however a run is split into blocks, the verdict is the same: exactly for every field
  but the root-mean-square tracking errors (sums of squares added block by block, equal
  to round-off);
- its numbers are those of the definitions, computed here the plain way (P11, the
  largest rise of ``S - supplied`` by brute force, the exergy books' residual).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import passivity
from amplifier.trajectory import Trajectory

NAMES = passivity.COLUMNS_NEEDED + ("Fa", "Fa_ref", "x", "x_ref")


@st.composite
def runs(draw):
    """``(columns, cuts)``: random columns of one length and block boundaries."""
    n = draw(st.integers(1, 60))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    cols = {name: rng.normal(size=n) for name in NAMES}
    cols["t"] = np.cumsum(rng.uniform(0.001, 0.1, size=n))
    if draw(st.booleans()):  # margins near zero: violations come and go
        cols["supplied"] = -cols["S_kinetic"][0] - cols["S_controller"][0] - cols["W_ex"][0] \
            + rng.choice([-1.0, 1.0], size=n) * rng.uniform(0.0, 1e-5, size=n)
    cuts = sorted(set(draw(st.lists(st.integers(0, n), max_size=8))) | {0, n})
    return cols, cuts


def _fed(cols, cuts, refs=(True, True), storage="exergy", tolerance=1e-6):
    m = passivity.Monitor(storage, tolerance, force_reference=refs[0],
                          position_reference=refs[1])
    for a, b in zip(cuts[:-1], cuts[1:]):
        m.feed({k: v[a:b] for k, v in cols.items()})
    return m.verdict()


def _numbers(v) -> dict:
    out = {"min_supplied": v.min_supplied, "energy_balance": v.energy_balance, "air": v.air,
           "passive": v.passive, "storage": v.storage}
    for k, sv in v.storages.items():
        out[k] = {**sv.summary(), "violations": sv.violations,
                  "S": np.asarray(sv.S).tolist(), "margin": np.asarray(sv.margin).tolist()}
    return out


@settings(max_examples=300, deadline=None)
@given(runs(), st.sampled_from(list(passivity.STORAGES)), st.booleans(), st.booleans())
def test_any_split_into_blocks_gives_the_verdict_of_one_block(run, storage, force, pos):
    cols, cuts = run
    whole = _fed(cols, [0, len(cols["t"])], (force, pos), storage)
    split = _fed(cols, cuts, (force, pos), storage)
    assert _numbers(split) == _numbers(whole)  # exact
    for key, value in whole.tracking.items():
        assert (split.tracking[key] is None) == (value is None)
        if value is not None:
            assert split.tracking[key] == pytest.approx(value, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(runs(), st.sampled_from(list(passivity.STORAGES)))
def test_numbers_are_those_of_the_definitions(run, storage):
    cols, cuts = run
    tol = 1e-6
    v = _fed(cols, cuts, storage=storage, tolerance=tol)
    S = cols["S_kinetic"] + cols["S_controller"] + cols[passivity.STORAGES[storage][0]]
    margin = cols["supplied"] + S[0]
    n = len(S)
    assert v.c2 == S[0] and v.min_margin == min(margin)
    assert v.passive == (min(margin) >= -tol)
    gap = S - cols["supplied"]
    assert v.max_generation == max(gap[j] - gap[i] for i in range(n) for j in range(i, n))
    bad = [i for i in range(n) if margin[i] < -tol]
    assert sum(1 for i in bad if i - 1 not in bad) == len(v.violations)
    assert [vi["t_start"] for vi in v.violations] == [cols["t"][i] for i in bad if i - 1 not in bad]
    w, ports = cols["W_ex"], cols["mech"] + cols["flow"] + cols["heat"]
    closure = max(abs((w - w[0]) - ports))
    scale = sum(max(abs(cols[k])) for k in ("W_ex", "mech", "flow", "heat"))
    assert v.energy_balance["exergy_residual"] == pytest.approx(closure / scale, rel=1e-12)
    assert v.air["mass_used"] == cols["air_in"][-1] - cols["air_in"][0]
    assert v.tracking["force_rms_error"] == pytest.approx(
        math.sqrt(np.mean((cols["Fa"] - cols["Fa_ref"]) ** 2)), rel=1e-12)


def test_no_samples_is_not_passive_and_every_number_is_nan():
    m = passivity.Monitor()
    m.feed({k: np.empty(0) for k in NAMES})
    v = m.verdict()
    assert not v.passive and math.isnan(v.c2) and math.isnan(v.min_margin)
    assert not v.trusted


def test_judge_feeds_an_in_memory_trajectory_as_one_block():
    rng = np.random.default_rng(1)
    cols = {name: rng.normal(size=50) for name in NAMES}
    cols["t"] = np.arange(50) * 0.01
    traj = Trajectory("s", "c", cols, has_force_reference=True)
    v = passivity.judge(traj, "adiabatic", 0.1, residual_tolerance=1e9)
    assert _numbers(v) == _numbers(_fed(cols, [0, 50], (True, False), "adiabatic", 0.1))
    assert v.tracking["position_rms_error"] is None and v.residual_tolerance == 1e9


def test_unknown_storage_is_refused():
    with pytest.raises(ValueError, match="unknown storage function 'nope'"):
        passivity.Monitor("nope")

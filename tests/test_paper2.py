"""Theorem 1 for two chambers (amplifier.paper.optimal2, docs/physics.md §10).

- The discrete Gouy-Stodola identity: on any node path that ends at the dead state, with
  the heats that balance each chamber's entropy, ``W_ex2 - W = T0 S_gen`` exactly (checks
  the transcription's first law against the closed-form joint exergy), so an optimum with
  ``q (1 - theta) >= 0`` never exceeds ``W_ex2``; and in the single-chamber limit (a
  rod-side chamber so long it acts as the atmosphere) the transcription gives the single
  chamber's work on the same schedule.
- The semi-analytic maximum (:func:`available_work`): reversible iff both adiabats reach
  ``T0`` inside the stroke; its process, discretised, converges to it.
- The optimiser: both chambers at ``T0`` (gap 0 up to the finite-Lambda loss, one
  isotherm of both), the replay against the transcription, and a structural gap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from amplifier.paper import optimal, optimal2

R = 287.05
PATM = 101325.0
T0 = 293.15


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def pairs(draw):
    """A closed pair with its dead state inside the stroke and a start state."""
    bore = draw(fl(0.02, 0.1))
    rod = bore * draw(fl(0.2, 0.7))
    stroke = draw(fl(0.05, 0.5))
    L1, L2 = draw(fl(2e-3, 0.03)), draw(fl(2e-3, 0.03))
    xbar = stroke * draw(fl(0.1, 0.9))
    pair = optimal2.ClosedPair.with_dead_state(draw(fl(1.5e5, 8e5)), xbar, bore=bore, rod=rod,
                                               L1=L1, L2=L2, stroke=stroke, patm=PATM, T0=T0)
    T1, T2 = draw(fl(0.7 * T0, 1.4 * T0)), draw(fl(0.7 * T0, 1.4 * T0))
    x = stroke * draw(fl(0.0, 1.0))
    return pair, T1, T2, x


@given(pairs(), st.integers(3, 30), st.integers(0, 2 ** 31 - 1))
def test_discrete_gouy_stodola_identity(state, N, seed):
    pair, T1, T2, x = state
    rng = np.random.default_rng(seed)
    # a random node path from the start to the dead state, inside the stroke
    xs = np.concatenate([[x], rng.uniform(0.0, pair.stroke, N - 1), [pair.x_dead]])
    th1 = np.concatenate([[T1 / T0], np.exp(rng.normal(0.0, 0.1, N - 1)), [1.0]])
    th2 = np.concatenate([[T2 / T0], np.exp(rng.normal(0.0, 0.1, N - 1)), [1.0]])
    l1 = (pair.L1 + xs) / pair.abar
    q1, q2 = optimal2.entropy_heats(pair, th1, th2, l1)
    w, sgen = optimal2.discrete_work(pair, th1, th2, l1, q1, q2)
    wex = pair.exergy(T1, T2, x)
    scale = pair.energy_unit
    assert wex - w == pytest.approx(sgen, abs=1e-9 * scale)
    # each interval with q (1 - theta) >= 0 at both ends adds >= 0 (the heat bound)
    for th, q in ((th1, q1), (th2, q2)):
        ok = (q * (1 - th[:-1]) >= 0) & (q * (1 - th[1:]) >= 0)
        tm = 0.5 * (th[:-1] + th[1:])
        assert np.all(q[ok] * (1 - tm[ok]) / tm[ok] >= 0)


@given(pairs())
def test_available_work_is_a_bound_and_reversible_iff_in_reach(state):
    pair, T1, T2, x = state
    aw = optimal2.available_work(pair, T1, T2, x)
    assert 0.0 <= aw["W_max"] <= aw["W_ex2"] * (1 + 1e-12) + 1e-12
    inside = all(0.0 <= aw[f"x{i}_star"] <= pair.stroke for i in (1, 2))
    assert aw["reversible"] == inside
    assert (aw["W_max"] == aw["W_ex2"]) == inside
    # a chamber at T0 is at its own x*
    if T1 == T0:
        assert aw["x1_star"] == pytest.approx(x)


@pytest.mark.parametrize("k", [0, 6, 16, 21])
def test_semi_analytic_process_converges_to_available_work(k):
    pair, grid = optimal2.default_grid()
    T1, T2, x = grid[k]
    aw = optimal2.available_work(pair, T1, T2, x)
    errs = []
    for N in (40, 160):
        th1, th2, l1, q1, q2 = optimal2.candidate_nodes(pair, T1, T2, x, N)
        # its heats balance the entropy exactly, so the identity holds for it too
        assert np.allclose((q1, q2), optimal2.entropy_heats(pair, th1, th2, l1), atol=1e-12)
        w, sgen = optimal2.discrete_work(pair, th1, th2, l1, q1, q2)
        assert sgen >= -1e-12 * pair.energy_unit
        errs.append(abs(w - aw["W_max"]) / aw["W_ex2"])
    assert errs[1] < 2e-3
    assert errs[1] <= errs[0] + 1e-9


def test_both_chambers_at_ambient_reach_the_joint_exergy():
    pair, _ = optimal2.default_grid()
    r = optimal2.solve(pair, T0, T0, 0.05, N=8, thermal_number=1e5, maxiter=300, restarts=0)
    assert r.work <= r.exergy
    assert 0.0 <= r.gap < 5e-4  # the finite-Lambda loss: 1.6e-5 measured
    assert r.exergy - r.work == pytest.approx(r.entropy_generation, rel=1e-6, abs=1e-12)
    # replay agrees with the transcription, and ends at the dead state
    assert abs(r.work_replay - r.work) < 1e-4 * r.exergy
    T1e, T2e, xe = r.end_replay
    assert xe == pytest.approx(pair.x_dead, abs=1e-9)
    assert T1e == pytest.approx(T0, rel=1e-3) and T2e == pytest.approx(T0, rel=1e-3)
    # one isotherm of both chambers, no heat away from T0
    assert r.heat_off_ambient() < 1e-2
    assert any(leg["heat"] == "1+2" for leg in r.legs())


def test_gap_scales_as_one_over_lambda_when_reversible():
    # both chambers at T0: the only loss is the finite conductance, ~ q^2 / Lambda
    pair, _ = optimal2.default_grid()
    g = {lam: optimal2.solve(pair, T0, T0, 0.05, N=8, thermal_number=lam, maxiter=300,
                             restarts=0, replay=False).gap for lam in (1e3, 1e4, 1e5)}
    assert g[1e4] == pytest.approx(g[1e3] / 10, rel=0.2)
    assert g[1e5] == pytest.approx(g[1e4] / 10, rel=0.2)


def test_single_chamber_limit():
    """A rod-side chamber 1 km long at ``patm`` acts as the atmosphere on the whole piston.

    Both transcriptions keep, per interval, the same entropy balance and first law, so the
    comparison is made on one schedule (the single chamber's optimum, nodes ``theta_k``,
    ``x_k``) evaluated by both: the discretisation's error is the same in both and drops out.
    Chamber 1's heats are then equal (``ln(l_k+1/l_k)`` does not depend on the length scale),
    and with chamber 2 on its ``T0`` isotherm (its heats balance ``ln(a2_k+1/a2_k)`` exactly)
    the two works differ only by chamber 2's isothermal work against the atmosphere's
    isobaric one: with ``m2 R T0 = patm A2 a2_0`` and ``u = (a2_0 - a2_N)/a2_0``,

        W_pair - W_single = patm A2 a2_0 (ln(1 - u) + u),   |ln(1 - u) + u| <= u^2 / (2 (1 - |u|)),

    which is ``O(stroke / L2)`` of the work; round-off is ``N eps`` of the energy unit
    ``(m1 + m2) R T0``. The same ``O(stroke / L2)`` bounds the exergy and the dead state:
    over the stroke chamber 2's pressure stays within ``patm stroke / (L2 - stroke)`` of
    ``patm``, so ``|W_ex2 - W_ex| <= patm A2 stroke^2 / (L2 - stroke)`` and the force balance
    moves ``L1 + xbar`` by at most that relative share.

    The optimiser is not asked to find this state's optimum: with ``m1 / (m1 + m2) = 1.5e-4``
    SLSQP's subproblems are ill-conditioned there and whether it reaches a feasible point
    depends on the CPU and the scipy build; the optimiser's claims are tested on the
    well-conditioned states above.
    """
    bore, rod, L1, L2, stroke = 0.04, 0.016, 0.01, 1000.0, 0.2
    A1 = math.pi * bore ** 2 / 4
    x, p1, T1 = 0.05, 2.5e5, 1.15 * T0
    pair = optimal2.ClosedPair.at(p1, T1, PATM, T0, x, bore=bore, rod=rod, L1=L1, L2=L2,
                                  stroke=stroke, patm=PATM, T0=T0)
    ch = optimal.ClosedChamber.at(p1, T1, x, A1=A1, L0=L1, patm=PATM, T0=T0)
    share = stroke / (L2 - stroke)
    assert pair.exergy(T1, T0, x) == pytest.approx(ch.exergy(T1, x),
                                                   abs=PATM * pair.A2 * stroke * stroke / (L2 - stroke))
    assert pair.L1 + pair.x_dead == pytest.approx(ch.dead_length, rel=share)
    r1 = optimal.solve(ch, T1, x, N=10, replay=False)
    # the single chamber's schedule in both transcriptions, its heats from the entropy balance
    cvn = 1.0 / (ch.gamma - 1.0)
    th1 = r1.T / T0
    lengths = L1 + r1.x
    q = (cvn * np.diff(np.log(th1)) + np.diff(np.log(lengths))) * 0.5 * (th1[:-1] + th1[1:])
    w_single = (ch.energy_unit * (np.sum(q) - cvn * (th1[-1] - th1[0]))
                - ch.F0 * (r1.x[-1] - r1.x[0]))
    th2 = np.ones_like(th1)
    q1, q2 = optimal2.entropy_heats(pair, th1, th2, lengths / pair.abar)
    assert q1 == pytest.approx(q, abs=1e-12)
    w_pair, _ = optimal2.discrete_work(pair, th1, th2, lengths / pair.abar, q1, q2)
    a2_0, a2_N = pair.lengths(r1.x[0])[1], pair.lengths(r1.x[-1])[1]
    u = (a2_0 - a2_N) / a2_0
    roundoff = 10 * len(q) * np.finfo(float).eps * pair.energy_unit
    assert w_pair - w_single == pytest.approx(PATM * pair.A2 * a2_0 * (math.log1p(-u) + u),
                                              abs=roundoff)
    assert abs(w_pair - w_single) <= PATM * pair.A2 * a2_0 * u * u / (2 * (1 - abs(u))) + roundoff
    assert abs(w_pair - w_single) <= share * abs(w_single)


@pytest.mark.slow
def test_structural_gap_matches_the_semi_analytic_process():
    # chamber 1 hot at x = 0.17 m: its adiabat reaches T0 only at x1* = 0.30 m, beyond the
    # stroke: the optimum drives the piston to the stop and cools chamber 1 there
    pair, grid = optimal2.default_grid()
    T1, T2, x = grid[16]
    aw = optimal2.available_work(pair, T1, T2, x)
    assert not aw["reversible"] and aw["stop1"] == pair.stroke
    L = optimal2.continuation(pair, T1, T2, x, N=24, thermal_numbers=(1e4, 1e5),
                              inits=("naive", "path2"), maxiter=600, restarts=1, ftol=1e-12)
    r = L.result
    assert r.work <= aw["W_max"] * (1 + 1e-6)  # nobody beats the semi-analytic maximum
    assert r.gap == pytest.approx(L.analytic_gap, abs=0.01)
    assert abs(r.work_replay - r.work) < 5e-3 * r.exergy
    assert float(np.max(r.x)) == pytest.approx(pair.stroke, abs=1e-9)
    assert any(leg["heat"].startswith("1*") for leg in r.legs())


def _check_double_files(tmp_path):
    import csv
    import json

    names = {p.name for p in tmp_path.iterdir()}
    assert {"fig5_phase_double.png", "fig5_phase_double.svg", "theorem1_double.csv",
            "theorem1_double.json"} <= names
    rows = list(csv.DictReader((tmp_path / "theorem1_double.csv").open()))
    data = json.loads((tmp_path / "theorem1_double.json").read_text())
    assert len(rows) == len(data["rows"]) == len(optimal2.FAST_GRID)
    for r in data["rows"]:
        assert r["W_opt"] <= r["W_ex2"] and r["gap"] >= 0.0
        assert abs(r["W_replay"] - r["W_opt"]) < 1e-3 * r["W_ex2"]


def test_two_chamber_section_files(tmp_path):
    from amplifier.paper import figures

    paths, text = figures.theorem1_double(tmp_path, fast=True)
    assert all(p.exists() for p in paths)
    _check_double_files(tmp_path)
    assert "Theorem 1 for two chambers" in text and "fig5_phase_double.png" in text


@pytest.mark.slow
def test_paper_command_writes_the_two_chamber_table(tmp_path):
    from amplifier import cli

    assert cli.main(["paper", "--out", str(tmp_path), "--fast"]) == 0
    _check_double_files(tmp_path)
    text = (tmp_path / "index.md").read_text()
    assert "Theorem 1 for two chambers" in text and "fig5_phase_double.png" in text


def test_paper_refuses_negative_jobs(tmp_path, capsys):
    from amplifier import cli

    out = tmp_path / "paper"
    assert cli.main(["paper", "--out", str(out), "--fast", "--jobs", "-1"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "hpa paper: --jobs: must be >= 0 (0: one per core), got -1"]
    assert not out.exists()

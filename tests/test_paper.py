"""Durbha & Li (2012): Propositions 2, 3 and Theorem 1 (amplifier.paper, docs/physics.md §7).

- Proposition 2: at ``T = T0`` the isothermal work is at least the adiabatic one (random
  states, closed forms of docs/physics.md §7), and equals the exergy.
- Proposition 3: the adiabatic leg to ``T0`` expands when ``T > T0`` and compresses when
  ``T < T0``; along it the exergy drops by exactly the work delivered.
- The adiabatic-then-isothermal path walked with the chamber ODE reproduces ``W_ex``.
- Theorem 1 by numerical optimal control on a few start states (coarse N): the optimum and
  its re-integrated schedule match ``W_ex`` to 1e-3, never exceed it, and have the
  adiabatic-then-isothermal structure.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier.paper import optimal

R = 287.05
PATM = 101325.0


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def chambers(draw, at_ambient=False):
    """A closed chamber and a start state ``(ch, T, x)``, SI units."""
    gamma = draw(fl(1.2, 1.67))
    T0 = draw(fl(250.0, 320.0))
    T = T0 if at_ambient else draw(fl(0.6 * T0, 1.6 * T0))
    p = draw(fl(0.3e5, 8e5))
    bore = draw(fl(0.01, 0.1))
    A1 = math.pi * bore ** 2 / 4.0
    L0 = draw(fl(1e-3, 0.05))
    x = draw(fl(0.0, 0.3))
    Ap = A1 * draw(fl(0.5, 1.0))
    ch = optimal.ClosedChamber.at(p, T, x, A1=A1, L0=L0, patm=PATM, T0=T0, Ap=Ap, R=R,
                                  gamma=gamma)
    return ch, T, x


def paper_chamber():
    A1 = math.pi * 0.04 ** 2 / 4.0
    return optimal.ClosedChamber.at(3e5, 293.15, 0.05, A1=A1, L0=0.01, patm=PATM, T0=293.15)


# --- Proposition 2 -----------------------------------------------------------------------

@given(chambers(at_ambient=True))
def test_prop2_isothermal_beats_adiabatic_at_ambient(state):
    ch, T, x = state
    w_iso, w_adb, w_ex = ch.isothermal(T, x), ch.adiabatic(T, x), ch.exergy(T, x)
    scale = max(abs(w_iso), ch.energy_unit * 1e-9)
    assert w_iso >= w_adb - 1e-9 * scale
    assert w_iso == pytest.approx(w_ex, rel=1e-9, abs=1e-9 * ch.energy_unit)


# --- Proposition 3 -----------------------------------------------------------------------

@given(chambers())
def test_prop3_direction_of_the_adiabatic_leg(state):
    ch, T, x = state
    x1, w1 = optimal.adiabat_to_ambient(ch, T, x)
    if T > ch.T0 * (1 + 1e-9):
        assert x1 > x  # expansion
    elif T < ch.T0 * (1 - 1e-9):
        assert x1 < x  # compression
    assert ch.L0 + x1 > 0.0
    # the leg is reversible: the exergy drops by the work delivered, and at T0
    e0, e1 = ch.exergy(T, x), ch.exergy(ch.T0, x1)
    assert e0 - e1 == pytest.approx(w1, rel=1e-7, abs=1e-9 * ch.energy_unit)
    # ... and the optimal total is the adiabatic leg plus the isotherm (Theorem 1)
    assert w1 + optimal.isotherm_to_dead(ch, x1) == pytest.approx(e0, rel=1e-7,
                                                                  abs=1e-9 * ch.energy_unit)


@settings(max_examples=20)
@given(chambers())
def test_numeric_adiabatic_then_isothermal_path_gives_exergy(state):
    ch, T, x = state
    w = optimal.walk(ch, T, x, "optimal")
    assert w.work == pytest.approx(ch.exergy(T, x), rel=1e-7, abs=1e-8 * ch.energy_unit)
    # the walk ends at the dead state
    assert w.x[-1] == pytest.approx(ch.x_dead, rel=1e-6, abs=1e-9)
    assert w.T[-1] == pytest.approx(ch.T0, rel=1e-9)


@pytest.mark.parametrize("process, storage", [("adiabatic", "adiabatic"), ("isothermal", "isothermal")])
def test_numeric_alternative_paths_give_their_storage(process, storage):
    ch = paper_chamber()
    for T, x in [(350.0, 0.05), (250.0, 0.1)]:
        w = optimal.walk(ch, T, x, process)
        assert w.work == pytest.approx(getattr(ch, storage)(T, x), rel=1e-8)


# --- Theorem 1 by optimal control ------------------------------------------------------

FAST_STATES = [(0.85, 0.5), (1.2, 0.5), (1.2, 1.5)]  # (T/T0, (L0+x)/Lbar)


@pytest.mark.parametrize("ratio", FAST_STATES)
def test_optimal_control_reaches_exergy(ratio):
    ch = paper_chamber()
    T = ratio[0] * ch.T0
    x = ratio[1] * ch.dead_length - ch.L0
    r = optimal.solve(ch, T, x, N=12)
    assert abs(r.rel_error) < 1e-3
    assert abs(r.replay_rel_error) < 1e-3
    # the transcription obeys the second law: never above the exergy
    assert r.work <= r.exergy * (1 + 1e-9)
    st_ = r.structure()
    assert st_["adiabatic_then_isothermal"], st_
    assert st_["heat_off_ambient_fraction"] < 1e-2
    # Proposition 3 on the optimiser's own answer
    assert st_["adiabatic_direction"] == ("expansion" if ratio[0] > 1 else "compression")
    x1, _ = optimal.adiabat_to_ambient(ch, T, x)
    assert st_["switch_x"] == pytest.approx(x1, abs=2e-3 * ch.dead_length)
    # the replay ends at the dead state
    T_end, x_end = r.end_replay
    assert T_end == pytest.approx(ch.T0, rel=1e-3)
    assert x_end == pytest.approx(ch.x_dead, rel=1e-9, abs=1e-12)


def test_optimal_control_from_the_perturbed_path_guess():
    ch = paper_chamber()
    r = optimal.solve(ch, 0.9 * ch.T0, 0.25 * ch.dead_length - ch.L0, N=12, init="path")
    assert abs(r.rel_error) < 1e-3 and abs(r.replay_rel_error) < 1e-3


def test_isothermal_start_needs_no_adiabatic_leg():
    ch = paper_chamber()
    r = optimal.solve(ch, ch.T0, 0.5 * ch.dead_length - ch.L0, N=10)
    assert abs(r.rel_error) < 1e-3
    st_ = r.structure()
    assert st_["adiabatic_direction"] == "none"
    assert st_["n_isothermal"] == 10


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


def test_paper_command_fast(tmp_path):
    """``hpa paper --fast`` with ``--jobs 1`` and ``--jobs 2`` (the two-chamber start
    states in a process pool): every file, the same two-chamber table, figure and index
    whatever the number of processes (only the timing column differs)."""
    import csv
    import json

    from amplifier import cli
    from amplifier.paper import optimal2

    folders = []
    for jobs in (1, 2):
        out = tmp_path / f"jobs{jobs}"
        assert cli.main(["paper", "--out", str(out), "--fast", "--jobs", str(jobs)]) == 0
        names = {p.name for p in out.iterdir()}
        for stem in ("fig3_pv_hot", "fig4_pv_cold", "fig5_phase", "fig6_temperature",
                     "fig7_storage", "fig5_phase_double"):
            assert f"{stem}.png" in names and f"{stem}.svg" in names
        assert {"index.md", "theorem1.csv", "theorem1.json", "theorem1_double.csv",
                "theorem1_double.json"} <= names
        text = (out / "index.md").read_text()
        assert "Theorem 1 check" in text and "fig7_storage.png" in text
        folders.append(out)
    a, b = folders
    rows = [list(csv.DictReader((f / "theorem1_double.csv").open())) for f in folders]
    assert len(rows[0]) == len(optimal2.FAST_GRID)
    assert list(rows[0][0]) == list(rows[1][0])  # the same columns in the same order
    assert _without_wall_time(rows[0]) == _without_wall_time(rows[1])
    docs = [json.loads((f / "theorem1_double.json").read_text()) for f in folders]
    assert _without_wall_time(docs[0].pop("rows")) == _without_wall_time(docs[1].pop("rows"))
    assert docs[0] == docs[1]
    for name in ("index.md", "fig5_phase_double.png"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name

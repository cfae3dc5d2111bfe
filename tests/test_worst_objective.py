"""``hpa worst --objective``: what the search minimises, and that the worst entry is the one
with the smallest objective.

- ``margin`` (the default) is ``min_margin``; ``fraction`` is ``min_margin / c2``, which ranks
  passive variants (``min_margin`` flat at their own ``c2``) by how close they came, and puts
  every violation below every passive variant; ``generation`` is ``-max_generation``;
- a variant that did not run scores the penalty under every objective.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from amplifier import cli, worst_case

energy = st.floats(0.0, 1e3)


@given(c2=energy, dip=st.floats(0.0, 1.0), gen=energy)
def test_fraction_ranks_passive_variants_by_how_close_they_came(c2, dip, gen):
    """A passive variant scores in [0, 1] (the share of its bound left), whatever its c2,
    and any violation scores below 0."""
    passive = {"status": "ok", "c2": c2, "min_margin": c2 * (1.0 - dip), "max_generation": gen}
    f = worst_case.objective_value("fraction", passive)
    assert -1e-12 <= f <= 1.0 + 1e-12
    violated = dict(passive, min_margin=-1e-3)
    assert worst_case.objective_value("fraction", violated) < 0.0 <= f + 1e-12
    assert worst_case.objective_value("margin", passive) == passive["min_margin"]
    assert worst_case.objective_value("generation", passive) == -gen


@pytest.mark.parametrize("objective", worst_case.OBJECTIVES)
@pytest.mark.parametrize("row", [{"status": "failed", "min_margin": -5.0, "c2": 1.0},
                                 {"status": "ok", "min_margin": None, "c2": 1.0},
                                 {"status": "invalid"}])
def test_a_variant_that_did_not_run_scores_the_penalty(objective, row):
    assert worst_case.objective_value(objective, row) == worst_case.PENALTY


def test_the_worst_entry_has_the_smallest_objective(tmp_path, capsys):
    """Over a passive box (``closed`` never violates) the search under ``fraction`` writes
    the objective of every evaluation and picks the smallest as the worst case."""
    out = tmp_path / "w"
    code = cli.main(["worst", "wall-contact", "--controller", "closed",
                     "--vary", "human.damping=0:200", "--vary", "human.stiffness=500:3000",
                     "--budget", "8", "--duration", "0.3", "--objective", "fraction",
                     "--jobs", "1", "--no-progress", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "worst.json").read_text())
    assert doc["objective"] == "fraction"
    scores = [h["objective"] for h in doc["history"]]
    assert all(0.0 <= f <= 1.0 + 1e-9 for f in scores)
    assert doc["worst"]["objective"] == min(scores)
    for h in doc["history"]:
        assert h["objective"] == pytest.approx(h["min_margin"] / max(h["c2"], 1e-6))


@given(margin=st.lists(st.floats(-1e3, 1e3, allow_subnormal=False), min_size=1, max_size=50))
@example(margin=[2.0, -2.2250738585072014e-308])
def test_retained_is_the_least_share_of_the_running_maximum(margin):
    """``margin_retained`` is at most 1 (the first sample, where the margin is its own
    maximum) once the maximum is above the floor, below 0 exactly where the margin is, and
    equals the brute-force minimum. Margins are normal floats: a subnormal one (-5e-324)
    divided by a maximum of 2 J rounds to -0.0, which no float arithmetic keeps below 0;
    the smallest normal one over the largest maximum drawn (1e3 J) is still a subnormal
    below 0."""
    from amplifier import summary

    r = summary.retained(margin)
    brute = min(m / max(max(margin[:i + 1]), summary.RETAINED_FLOOR)
                for i, m in enumerate(margin))
    assert r == pytest.approx(brute, rel=1e-12, abs=1e-12)
    assert (r < 0.0) == (min(margin) < 0.0)
    if margin[0] >= summary.RETAINED_FLOOR:
        assert r <= 1.0


def test_retained_ranks_passive_variants_where_the_margin_never_fell_below_c2(tmp_path,
                                                                              capsys):
    """On an amplifying controller's passive box the ``fraction`` objective is flat at 1 (the
    human supplies energy from the first sample) and ``retained`` is not: each entry scores
    its ``margin_retained``, in [0, 1], the compiled summary's number."""
    out = tmp_path / "w"
    code = cli.main(["worst", "wall-contact", "--controller", "passive_force_scaling",
                     "--vary", "controller.rho=2:12", "--vary", "human.stiffness=1000:4000",
                     "--budget", "6", "--duration", "1.0", "--objective", "retained",
                     "--jobs", "1", "--no-progress", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "worst.json").read_text())
    scores = [h["objective"] for h in doc["history"]]
    assert all(h["objective"] == h["margin_retained"] for h in doc["history"])
    assert all(0.0 <= f <= 1.0 for f in scores)
    assert len(set(scores)) > 1
    assert doc["worst"]["objective"] == min(scores)
    from amplifier import api, scenario, summary
    for h in doc["history"][:2]:   # the compiled summary's number is the monitor's
        rho = h["values"]["controller.rho"]
        s = api.load("wall-contact", ["simulation.duration=1.0",
                                      f"human.stiffness={h['values']['human.stiffness']!r}"])
        s = scenario.with_named_controller(s, "passive_force_scaling",
                                           [f"controller.rho={rho!r}"])
        traj = api.simulate(s)
        assert h["margin_retained"] == pytest.approx(
            summary.retained(api.judge(traj).main.margin), rel=1e-9, abs=1e-12)

"""The exergy gate's cost bound (:func:`amplifier.controllers.books.flow_exergy_bounds`,
:func:`amplifier.controllers.books.hold_cost_bound`): it bounds the predicted cost from above on any
state, so a command it clears is one the prediction would have passed; and the law's
commands do not change when the bound is withdrawn (docs/physics.md §8)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import scenario, simulation
from amplifier.controllers import books
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers.base import PlantInfo

ROOT = Path(__file__).resolve().parents[1]


def numbers(iso: bool, ps: float, Ts: float, T0: float, ap_share: float) -> np.ndarray:
    """The plant numbers of a single chamber (bore 40 mm) with the given supply, ambient
    temperature and valve (orifice Cf 0.8, 2 mm^2, or ISO 6358 C 8e-9 m^3/(s Pa), b 0.3)."""
    A1 = math.pi * 0.02 ** 2
    plant = PlantInfo(R=287.05, gamma=1.4, T0=T0, patm=101325.0, ps=ps, Ts=Ts, A1=A1,
                      Ap=A1 * ap_share, L0=0.01, stroke=0.2, Mp=2.0,
                      valve_model=1 if iso else 0, valve_c1=8e-9 if iso else 0.8,
                      valve_c2=0.3 if iso else 2e-6, pcr=0.5283, period=1e-3, spool_lag=0.0,
                      double=False, A2=0.0, L2=0.0, valve_config=0)
    return books.plant_numbers(books.N_TANK_K, plant, 4.0, 0.0)


@settings(max_examples=300, deadline=None)
@given(iso=st.booleans(), ps=st.floats(2e5, 1e6), Ts=st.floats(250.0, 400.0),
       T0=st.floats(250.0, 330.0), ap_share=st.floats(0.6, 1.0),
       u=st.floats(-1.0, 1.0), x=st.floats(-0.005, 0.2), v=st.floats(-2.0, 2.0),
       p_share=st.floats(0.2, 1.2), T=st.floats(150.0, 700.0),
       dt=st.sampled_from([1e-4, 5e-4, 1e-3, 2.5e-3, 1e-2]))
def test_the_bound_is_above_the_predicted_cost(iso, ps, Ts, T0, ap_share, u, x, v, p_share,
                                                T, dt):
    """``hold_cost <= hold_cost_bound`` from any chamber state (below the atmosphere, above
    the supply, hot or cold, moving either way), over one or several Euler sub-steps, for
    both valve models; the venting bound is finite only where ``A1 >= Ap`` (zero where they
    are equal: venting never lets exergy in)."""
    k = numbers(iso, ps, Ts, T0, ap_share)
    fill, vent = books.flow_exergy_bounds(k)
    assert math.isfinite(fill) and fill > 0.0
    assert vent >= 0.0 and (vent == 0.0) == (ap_share == 1.0)
    p = p_share * ps
    cost = books.hold_cost(k, u, x, v, p, T, dt)
    assert cost <= books.hold_cost_bound(u, dt, fill, vent)


def test_the_bound_is_inf_where_its_sign_argument_fails():
    """``A1 < Ap``: air leaving for the exhaust may carry exergy in, so venting has no
    finite bound (the gate then predicts every venting command)."""
    k = numbers(False, 6e5, 293.15, 293.15, 1.0)
    k[books.K_AP] = 1.2 * k[books.K_A1]
    fill, vent = books.flow_exergy_bounds(k)
    assert math.isfinite(fill) and vent == math.inf
    assert books.hold_cost_bound(-0.5, 1e-3, fill, vent) == math.inf


def commands(path: Path, bounded: bool, duration: float) -> np.ndarray:
    """The valve commands of passive_force_scaling's Python law on a bundled scenario, with
    the gate's cost bound (default) or without it (both bounds ``inf``)."""
    s = scenario.load(str(path), ["controller={type: passive_force_scaling, rho: 4.0}",
                                  f"simulation.duration={duration}"])
    if not bounded:
        original = pfs.PassiveForceScaling.__init__

        def init(self, *a, **kw):
            original(self, *a, **kw)
            self.law_numbers[pfs.K_FILL_RATE] = math.inf
            self.law_numbers[pfs.K_VENT_RATE] = math.inf

        pfs.PassiveForceScaling.__init__ = init
    old = os.environ.get("AMPLIFIER_COMPILED")
    os.environ["AMPLIFIER_COMPILED"] = "interval"  # the Python law at every sample
    try:
        tr = simulation.simulate(s)
    finally:
        if not bounded:
            pfs.PassiveForceScaling.__init__ = original
        if old is None:
            os.environ.pop("AMPLIFIER_COMPILED")
        else:
            os.environ["AMPLIFIER_COMPILED"] = old
    return np.asarray(tr["u"])


def test_the_bound_changes_no_command():
    """On the paper task (the gate throttles at the start, the tank empty) the commands are
    the same, bit for bit, with the bound and without it: the bound only spares the
    prediction of commands the prediction passes."""
    path = ROOT / "scenarios" / "paper-sinusoid.yaml"
    a, b = commands(path, True, 1.0), commands(path, False, 1.0)
    assert a.shape == b.shape and np.array_equal(a, b)

"""The invariant of ``passive_force_scaling``'s gate, as a property of the gate itself
(docs/controllers.md, "The invariant, its assumptions and what is proved").

Over drawn measurements (arbitrary states, not a trajectory: the tank's books jump as the
drawn exergy does), drawn commands in place of the servo's and drawn lags, rates,
amplifications and initial levels, every filling the gate lets through keeps

    G_k - tank_reserve - q_k + drain_k - safety cost_k(u)  >=  R_k(u)

at the command ``u`` it lets through, ``R`` the reserve of that command's own predicted
motion (``max`` of the braking reserve at its peak and ``rho`` times the human's absorbed
work). The two rules declared to let the level go below it, the pushed-back rule and the
turnover limit, are left out where they acted (their counters say so); every other
filling is checked. The controller runs in its Python class (the compiled copy would not
see the swapped servo; it samples through the same law functions).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings, target
from hypothesis import strategies as st

from amplifier.controllers import books, registry
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers.base import Measurement, PlantInfo

SAMPLES = st.lists(st.tuples(st.floats(0.0, 0.15), st.floats(-0.5, 0.8),   # x m, v m/s
                             st.floats(0.9e5, 6e5), st.floats(250.0, 350.0),  # p Pa, T K
                             st.floats(-300.0, 300.0), st.floats(-300.0, 100.0),  # Fh, Fe N
                             st.floats(-1.0, 1.0)),  # the command asked for
                   min_size=2, max_size=25)


def _info(lag: float, period: float) -> PlantInfo:
    """The single chamber of the compiled-law tests (bore 40 mm, 2 kg, a 6 bar supply)."""
    return PlantInfo(R=287.05, gamma=1.4, T0=293.15, patm=101325.0, ps=6e5, Ts=300.0,
                     A1=1.26e-3, Ap=1.26e-3, L0=0.01, stroke=0.2, Mp=2.0, valve_model=0,
                     valve_c1=0.8, valve_c2=2e-6, pcr=0.528, period=period, spool_lag=lag)


@settings(max_examples=60, deadline=None)
@given(samples=SAMPLES, rho=st.floats(1.0, 20.0), lag=st.sampled_from([0.0, 2e-3, 1e-2]),
       period=st.sampled_from([5e-4, 1e-3, 1e-2]), initial=st.floats(0.0, 30.0))
def test_every_filling_let_through_keeps_the_invariant(samples, rho, lag, period, initial):
    cfg = registry.config_model("passive_force_scaling").model_validate(
        {"type": "passive_force_scaling", "rho": rho, "tank_initial": initial})
    c = registry.build(cfg, _info(lag, period))
    asked = [0.0]
    first: dict = {}
    servo, predict, reserve = pfs.servo, pfs.motion_prediction, pfs.braking_reserve

    def drawn_servo(k, x, v, p, T, ref, dref):
        _, e = servo(k, x, v, p, T, ref, dref)   # the force error the reserve reads
        return asked[0], e

    def recorded_prediction(k, s, u, *args, **kw):
        first.setdefault("prediction", (s.copy(), args))  # the state before the spool moves
        return predict(k, s, u, *args, **kw)

    def recorded_reserve(k, s, x, v, p, T, e, Me):
        first.setdefault("reserve", (e, Me))
        return reserve(k, s, x, v, p, T, e, Me)

    k, s = c.law_numbers, c.law_state
    checked = 0
    for i, (x, v, p, T, Fh, Fe, u) in enumerate(samples):
        asked[0] = u
        first.clear()
        pushed, turned = s[books.T_PUSHED], s[pfs.S_N_REVERSAL]
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(pfs, "servo", drawn_servo)
            mp.setattr(pfs, "motion_prediction", recorded_prediction)
            mp.setattr(pfs, "braking_reserve", recorded_reserve)
            u_out = c.sample(Measurement(t=i * period, x=x, v=v, p=p, T=T, Fh=Fh, Fe=Fe))
        if u_out <= 0.0 or s[books.T_PUSHED] != pushed or s[pfs.S_N_REVERSAL] != turned:
            continue
        before, args = first["prediction"]
        e, Me = first["reserve"]
        v_pk, W_h = predict(k, before, u_out, *args)
        R = max(reserve(k, before, x, v_pk, p, T, e, Me), rho * W_h)
        dt = books.hold_period(k)
        avail = (s[books.T_LEVEL] - k[books.K_RESERVE] - s[books.SI_ERROR]
                 + min(0.0, rho * Fh * v) * dt)
        cost = books.gate_cost(k, u_out, x, v, p, T, dt)
        assert math.isfinite(cost) and cost <= avail - R + 1e-9, (i, u, u_out, avail, R, cost)
        checked += 1
    target(float(checked))  # towards sequences with many fillings to check


def _reserve(k, s, u, x, v, p, T, e, Fh, F_env, M, Me, dt) -> float:
    """The reserve of the filling ``u``'s own motion (as :func:`pfs.lazy_reserve`)."""
    v_pk, W_h = pfs.motion_prediction(k, s, u, x, v, p, T, Fh, F_env, M, dt, True)
    return max(pfs.braking_reserve(k, s, x, v_pk, p, T, e, Me), k[books.K_RHO] * W_h)


# a state where the prediction is not monotone in the opening: the motion pushed back
# near the supply pressure turns over within the hold, and the smaller filling 0.348 has
# a reserve of 12.89 J against 12.21 J at the servo's 0.760 (drawn, 1 in 300 states)
@example(x=0.0054376644585351075, v=-0.13988053090462016, p=587344.5282918959,
         T=266.48252160232965, Fh=-143.31964238172247, F_env=-84.23046494905202,
         M=25.219163760233606, e=35.28731602842214, Me=25.83684848526655,
         rho=9.773927035895499, u_servo=0.7602221564048733, u=0.3476577357467211, spare=0.05)
@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.0, 0.15), v=st.floats(-0.5, 0.8), p=st.floats(0.9e5, 6e5),
       T=st.floats(250.0, 350.0), Fh=st.floats(-300.0, 300.0), F_env=st.floats(-300.0, 100.0),
       M=st.floats(2.0, 32.0), e=st.floats(-50.0, 50.0), Me=st.floats(0.0, 30.0),
       rho=st.floats(1.0, 20.0), u_servo=st.floats(0.0, 1.0), u=st.floats(0.0, 1.0),
       spare=st.floats(0.0, 1.0))
def test_a_shrunk_filling_is_checked_against_its_own_reserve(x, v, p, T, Fh, F_env, M, e,
                                                             Me, rho, u_servo, u, spare):
    """The gate prices the reserve at the servo's filling and shrinks it to what the level
    affords; ``reserve_kept_at`` then holds the shrunk filling to its own motion's reserve
    (where that is larger it shrinks again, or shuts): the filling that reaches the valve
    keeps the invariant at itself."""
    u = min(u, u_servo)
    cfg = registry.config_model("passive_force_scaling").model_validate(
        {"type": "passive_force_scaling", "rho": rho})
    c = registry.build(cfg, _info(0.0, 1e-2))
    k, s = c.law_numbers, c.law_state
    dt = books.hold_period(k)
    args = (x, v, p, T, e, Fh, F_env, M, Me, dt)
    R = _reserve(k, s, u_servo, x, v, p, T, e, Fh, F_env, M, Me, dt)
    drain = min(0.0, rho * Fh * v) * dt
    # the level the gate left u in: it affords u's cost on top of the servo's reserve
    s[books.T_LEVEL] = (k[books.K_RESERVE] - drain + R + books.gate_cost(k, u, x, v, p, T, dt)
                        + spare)
    s[books.SI_ERROR] = 0.0
    u_kept, R_kept = pfs.reserve_kept_at(k, s, u, R, *args)
    assert 0.0 <= u_kept <= u and R_kept >= R
    if u_kept > 0.0:
        avail = s[books.T_LEVEL] - k[books.K_RESERVE] - s[books.SI_ERROR] + drain
        assert _reserve(k, s, u_kept, x, v, p, T, e, Fh, F_env, M, Me, dt) <= R_kept
        assert books.gate_cost(k, u_kept, x, v, p, T, dt) <= avail - R_kept + 1e-9

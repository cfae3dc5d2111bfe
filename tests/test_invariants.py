"""Plant-level invariants: mass, energy and exergy books along simulated trajectories.

The plant (:func:`amplifier.plant.evaluate`) is integrated with
:func:`amplifier.integrate.hold_interval` one 1 ms hold interval at a time, with the valve
command held over each interval, as the simulator does (docs/physics.md §8-9). The models are
built by hand with :func:`amplifier.plant.make_params`, so nothing here depends on the
scenario schema.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import environment, human, integrate, plant, profiles
from amplifier.layout import Row
from amplifier.physics import chamber, storage, valve

BORE = 0.04
A1 = math.pi * BORE ** 2 / 4.0
L0 = 0.01
STROKE = 0.2
PS = 6e5
T0 = 293.15
PATM = 101325.0
MP = 2.0
DT = 1e-3
RTOL = 1e-10

# plant tests are ~100x costlier than kernel tests: a fraction of the profile's budget
PLANT_EXAMPLES = max(3, settings.default.max_examples // 15)

HEAT = {"adiabatic": (chamber.ADIABATIC, 0.0), "conductive": (chamber.CONDUCTIVE, 2.0),
        "wall": (chamber.WALL, 200.0), "isothermal": (chamber.ISOTHERMAL, 0.0)}


def make_model(heat=chamber.ADIABATIC, K=0.0, viscous=0.0, coulomb=0.0, env=None,
               force=None, Ap=A1, rho=0.0, valve_model=0, tau=0.0, L0_=L0, stop_k=1e6,
               stop_c=2000.0):
    """A PlantModel of a 40 mm bore, 200 mm stroke cylinder with a 2 kg load (SI units)."""
    if valve_model == 0:
        c1, c2, pcr = 0.8, 2e-6, valve.critical_ratio(1.4)
    else:  # ISO 6358 with about the same sonic flow as the orifice
        c1, c2, pcr = 3e-9, 0.3, 0.3
    P = plant.make_params(R=287.05, gamma=1.4, T0=T0, patm=PATM, ps=PS, Ts=T0, A1=A1, Ap=Ap,
                          bore=BORE, L0=L0_, stroke=STROKE, heat_model=heat, heat_K=K,
                          viscous=viscous, coulomb=coulomb, coulomb_velocity=1e-3,
                          stop_k=stop_k, stop_c=stop_c, valve_model=valve_model, valve_c1=c1,
                          valve_c2=c2, pcr=pcr, tau=tau, Mp=MP, rho=rho,
                          human_model=human.FORCE)
    if force is None:
        force = ("sine", {"amplitude": 50.0, "frequency": 2.0, "offset": 0.0})
    hp = profiles.encode(*force)
    rows = np.array(env if env is not None else [[environment.FREE, 0, 0, 0]], float)
    return plant.PlantModel(params=P, human_profile=hp, environment=rows)


def W_ex(model, Y):
    p, y = model.named, plant.STATES.view(Y[:, :plant.N_STATES])
    return storage.exergy(y.m, y.T, y.x, R=p.R, gamma=p.gamma, T0=p.T0, F0=p.patm * p.Ap,
                          L0=p.L0)


# an extra quadrature kept by the test itself, as a row added to the plant's state table
# (the plant keeps the human's and the end stops' work, human_work and stop_work)
AUG = plant.STATES.extended([Row("fe_work", "J", "integral of Fe v")])
FE_WORK = AUG.index("fe_work")
FH_WORK, STOP_WORK = plant.HUMAN_WORK, plant.STOP_WORK
N_AUG = AUG.count


def run(model, y0, commands, rtol=RTOL, dt=DT):
    """Integrate over ``len(commands)`` hold intervals of ``dt`` s; states at every sample.

    Returns an array ``(n + 1, N_AUG)``: the plant state (with the work quadratures of the
    human and the end stops) followed by the test's own of the environment.
    """
    P, hp, env = model.params, model.human_profile, model.environment
    out = np.empty(plant.N_OUTPUTS)
    u_box = [0.0]

    def f(t, y, d):
        d[:plant.N_STATES] = 0.0  # the rows a single chamber does not write (§10) stay put
        plant.evaluate(t, y[:plant.N_STATES], plant.inputs(u_box[0]), P, hp, env,
                       d[:plant.N_STATES], out)
        d[FE_WORK] = out[plant.O_FE] * y[plant.V]

    m_ref = PS * A1 * (model.p("L0") + STROKE) / (model.p("R") * T0)
    e_ref = PS * A1 * STROKE
    scale = np.full(N_AUG, e_ref)
    sc = AUG.view(scale)
    sc.x, sc.v, sc.m, sc.T, sc.a, sc.air_in = STROKE, 1.0, m_ref, T0, 1.0, m_ref
    atol = rtol * scale
    y = np.zeros(N_AUG)
    y[:len(y0)] = y0
    Y = np.empty((len(commands) + 1, N_AUG))
    Y[0] = y
    h = 1e-4
    for i, u in enumerate(commands):
        u_box[0] = float(u)
        y, h, _, _ = integrate.hold_interval(f, i * dt, (i + 1) * dt, y, h, rtol, atol)
        Y[i + 1] = y
    return Y


def outputs(model, Y, commands):
    """Plant outputs at the samples (command of the interval that starts there)."""
    P, hp, env = model.params, model.human_profile, model.environment
    O = np.empty((len(Y), plant.N_OUTPUTS))
    dy = np.empty(plant.N_STATES)
    cmds = np.append(commands, commands[-1] if len(commands) else 0.0)
    for i, y in enumerate(Y):
        plant.evaluate(i * DT, y[:plant.N_STATES], plant.inputs(float(cmds[i])), P, hp, env, dy,
                       O[i])
    return O


def exergy_residual(model, Y):
    """``W_ex(t) - W_ex(0) - (mech + flow + heat)`` and the energy scale of the books, J."""
    W = W_ex(model, Y)
    books = Y[:, plant.MECH] + Y[:, plant.FLOW] + Y[:, plant.HEAT]
    scale = max(np.abs(W).max(), np.abs(Y[:, plant.MECH]).max(), np.abs(Y[:, plant.FLOW]).max(),
                np.abs(Y[:, plant.HEAT]).max())
    return (W - W[0]) - books, scale


# --- valve shut: mass, energy --------------------------------------------------------------

SPRING = [[environment.SPRING, 500.0, 0.0, 0.1]]


def test_valve_shut_keeps_mass_and_conserves_energy_without_losses():
    """Kh = 0, no friction, an undamped spring: W_ex + KE + spring - int Fh v is constant."""
    k, rest = SPRING[0][1], SPRING[0][3]
    model = make_model(env=SPRING, rho=0.5,
                       force=("sine", {"amplitude": 40.0, "frequency": 1.5, "offset": 0.0}))
    y0 = plant.initial_state(0.1, 0.0, 1.5e5, 320.0, 0.0, model.params)
    n = int(round(2.0 / DT))
    Y = run(model, y0, np.zeros(n))
    x, v, m = Y[:, plant.X], Y[:, plant.V], Y[:, plant.M]
    assert np.all((x > 0.0) & (x < STROKE)), "the test must stay off the end stops"
    assert np.ptp(x) > 0.02, "the piston must actually move"
    assert np.all(np.abs(m - m[0]) <= 1e-12 * m[0])
    assert np.all(Y[:, plant.AIR_IN] == 0.0) and np.all(Y[:, plant.FLOW] == 0.0)
    assert np.all(Y[:, plant.HEAT] == 0.0) and np.all(Y[:, plant.FRICTION] == 0.0)
    Wx = W_ex(model, Y)
    spring = 0.5 * k * (x - rest) ** 2
    total = Wx + 0.5 * MP * v ** 2 + spring - Y[:, FH_WORK]
    scale = max(Wx.max(), (0.5 * MP * v ** 2).max(), spring.max(), np.abs(Y[:, FH_WORK]).max())
    assert np.abs(total - total[0]).max() <= 1e-8 * scale
    # the environment's work is the spring energy it gave up
    assert np.abs(Y[:, FE_WORK] + spring - spring[0]).max() <= 1e-8 * scale
    # the supply-rate quadrature: int ((rho + 1) Fh + Fe) v
    rho = model.p("rho")
    assert np.abs(Y[:, plant.SUPPLIED] - (rho + 1.0) * Y[:, FH_WORK] - Y[:, FE_WORK]).max() \
        <= 1e-8 * scale


@pytest.mark.parametrize("heat", ["conductive", "wall"])
def test_valve_shut_losses_equal_heat_and_friction_dissipation(heat):
    """W_ex + KE - int (Fh + Fe) v decreases by exactly -heat + friction (docs/physics.md §6a, §8)."""
    code, K = HEAT[heat]
    env = [[environment.SPRING, 500.0, 5.0, 0.1]]
    model = make_model(heat=code, K=K, viscous=30.0, coulomb=10.0, env=env,
                       force=("sine", {"amplitude": 40.0, "frequency": 1.5, "offset": 0.0}))
    y0 = plant.initial_state(0.1, 0.3, 1.5e5, 340.0, 0.0, model.params)
    n = int(round(2.0 / DT))
    Y = run(model, y0, np.zeros(n))
    x, v, m = Y[:, plant.X], Y[:, plant.V], Y[:, plant.M]
    assert np.all((x > 0.0) & (x < STROKE)), "the test must stay off the end stops"
    assert np.all(Y[:, STOP_WORK] == 0.0)
    assert np.all(np.abs(m - m[0]) <= 1e-12 * m[0])
    heat_q, fric = Y[:, plant.HEAT], Y[:, plant.FRICTION]
    assert np.all(np.diff(heat_q) <= 0.0) and np.all(np.diff(fric) >= 0.0)
    D = W_ex(model, Y) + 0.5 * MP * v ** 2 - Y[:, FH_WORK] - Y[:, FE_WORK]
    decrease = D[0] - D
    losses = -heat_q + fric
    assert losses[-1] > 0.1, "the test must dissipate noticeably"
    scale = max(np.abs(D).max(), np.abs(Y[:, FH_WORK]).max(), np.abs(Y[:, FE_WORK]).max())
    assert np.all(np.diff(D) <= 1e-10 * scale)
    assert np.abs(decrease - losses).max() <= 1e-7 * losses[-1] + 1e-10 * scale
    # the plant's own friction quadrature is int -Ff v with Ff = -(c v + Fc tanh(v/vs))
    assert fric[-1] > 0.0


# --- valve open: exergy books close -----------------------------------------------------

def _random_commands(seed, n):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, n)


@pytest.mark.parametrize("heat", list(HEAT))
def test_exergy_books_close_with_valve_open(heat):
    code, K = HEAT[heat]
    model = make_model(heat=code, K=K, viscous=20.0, coulomb=5.0,
                       force=("sine", {"amplitude": 80.0, "frequency": 3.0, "offset": -150.0}))
    T_init = T0 if heat == "isothermal" else 330.0
    y0 = plant.initial_state(0.05, 0.0, 2.5e5, T_init, 0.0, model.params)
    cmds = _random_commands(7, 300)
    Y = run(model, y0, cmds)
    res, scale = exergy_residual(model, Y)
    assert np.abs(res).max() < 1e-8 * scale
    assert Y[-1, plant.AIR_IN] > 0.0 and np.ptp(Y[:, plant.M]) > 0.0
    if heat in ("conductive", "wall"):
        assert Y[-1, plant.HEAT] < 0.0
    else:  # no heat (adiabatic) or heat at T0, which carries no exergy (isothermal)
        assert np.all(Y[:, plant.HEAT] == 0.0)
    if heat == "isothermal":
        assert np.all(Y[:, plant.TEMP] == T0)


@settings(max_examples=PLANT_EXAMPLES)
@given(heat=st.sampled_from(list(HEAT)), K=st.floats(0.1, 10.0), valve_model=st.sampled_from([0, 1]),
       ap_ratio=st.floats(0.5, 1.0), p0=st.floats(1.2e5, 6e5), T_init=st.floats(250.0, 400.0),
       x0=st.floats(0.02, 0.15), v0=st.floats(-0.5, 0.5), offset=st.floats(-300.0, 0.0),
       seed=st.integers(0, 2 ** 32 - 1))
def test_exergy_books_close_on_random_runs(heat, K, valve_model, ap_ratio, p0, T_init, x0, v0,
                                           offset, seed):
    code, _ = HEAT[heat]
    if heat == "wall":
        K *= 100.0  # film coefficient W/(m^2 K) on a ~0.02 m^2 wall
    if heat == "isothermal":
        T_init = T0
    model = make_model(heat=code, K=K, viscous=10.0, coulomb=5.0, valve_model=valve_model,
                       Ap=ap_ratio * A1,
                       force=("sine", {"amplitude": 60.0, "frequency": 2.0, "offset": offset}))
    y0 = plant.initial_state(x0, v0, p0, T_init, 0.0, model.params)
    Y = run(model, y0, _random_commands(seed, 100))
    res, scale = exergy_residual(model, Y)
    assert np.abs(res).max() < 1e-8 * scale
    assert np.all(Y[:, plant.M] > 0.0) and np.all(Y[:, plant.TEMP] > 0.0)
    assert np.all(np.diff(Y[:, plant.HEAT]) <= 0.0)  # heat only destroys exergy
    assert np.all(np.diff(Y[:, plant.FRICTION]) >= 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("heat", list(HEAT))
def test_exergy_books_close_over_long_runs(heat):
    code, K = HEAT[heat]
    model = make_model(heat=code, K=K, viscous=20.0, coulomb=5.0,
                       force=("sine", {"amplitude": 80.0, "frequency": 3.0, "offset": -150.0}))
    T_init = T0 if heat == "isothermal" else 330.0
    y0 = plant.initial_state(0.05, 0.0, 2.5e5, T_init, 0.0, model.params)
    Y = run(model, y0, _random_commands(11, 3000))
    res, scale = exergy_residual(model, Y)
    assert np.abs(res).max() < 1e-8 * scale


def test_spool_lag_keeps_books_closed():
    model = make_model(heat=chamber.CONDUCTIVE, K=2.0, tau=5e-3,
                       force=("sine", {"amplitude": 80.0, "frequency": 3.0, "offset": -150.0}))
    y0 = plant.initial_state(0.05, 0.0, 2.5e5, 300.0, 0.0, model.params)
    cmds = _random_commands(3, 200)
    Y = run(model, y0, cmds)
    res, scale = exergy_residual(model, Y)
    assert np.abs(res).max() < 1e-8 * scale
    assert np.all(np.abs(Y[:, plant.SPOOL]) <= 1.0)


# --- isothermal model, venting below atmosphere -------------------------------------------

def test_isothermal_model_keeps_temperature_exactly():
    code, _ = HEAT["isothermal"]
    model = make_model(heat=code, force=("sine", {"amplitude": 100.0, "frequency": 4.0,
                                                  "offset": -100.0}))
    y0 = plant.initial_state(0.08, 0.0, 3e5, T0, 0.0, model.params)
    cmds = np.concatenate([np.ones(50), -np.ones(50), _random_commands(5, 100)])
    Y = run(model, y0, cmds)
    assert np.all(Y[:, plant.TEMP] == T0)
    assert np.ptp(Y[:, plant.M]) > 0.0 and np.ptp(Y[:, plant.X]) > 0.0
    O = outputs(model, Y, cmds)
    assert np.all(O[:, plant.O_HEAT_EX] == 0.0)
    assert np.all(O[:, plant.O_KH] == -1.0)


@pytest.mark.parametrize("heat,L0_", [("adiabatic", L0), ("conductive", L0), ("wall", L0),
                                      ("adiabatic", 1e-3)])
def test_venting_below_atmosphere_keeps_mass_and_temperature_positive(heat, L0_):
    """The human pulls the piston out while the valve vents: P falls far below Patm."""
    code, K = HEAT[heat]
    model = make_model(heat=code, K=K, L0_=L0_, force=("constant", {"value": 400.0}))
    y0 = plant.initial_state(0.0, 0.0, 2e5, T0, 0.0, model.params)
    cmds = -np.ones(300)
    Y = run(model, y0, cmds)
    O = outputs(model, Y, cmds)
    assert np.all(np.isfinite(Y))
    assert np.all(Y[:, plant.M] > 0.0) and np.all(Y[:, plant.TEMP] > 0.0)
    p = O[:, plant.O_P]
    assert p.min() < 0.5 * PATM, "the test must reach well below atmospheric pressure"
    assert O[:, plant.O_MDOT_OUT].max() > 0.0 and O[:, plant.O_MDOT_IN].max() > 0.0
    assert np.all((O[:, plant.O_MDOT_IN] == 0.0) | (O[:, plant.O_MDOT_OUT] == 0.0))
    # air drawn back in only while below atmosphere, at ambient temperature
    inflow = O[:, plant.O_MDOT_IN] > 0.0
    assert np.all(p[inflow] < PATM) and np.all(O[inflow, plant.O_T_IN] == T0)
    res, scale = exergy_residual(model, Y)
    assert np.abs(res).max() < 1e-8 * scale


# --- python-control export ---------------------------------------------------------------

@pytest.fixture(scope="module")
def nl_models():
    pytest.importorskip("control")
    models = {lag: make_model(heat=chamber.CONDUCTIVE, K=1.0, viscous=10.0, coulomb=2.0,
                              tau=(4e-3 if lag else 0.0),
                              env=[[environment.SPRING, 300.0, 5.0, 0.1],
                                   [environment.MASS, 1.0, 9.81, 0.0]])
              for lag in (False, True)}
    return {lag: (mdl, plant.to_nlsys(mdl)) for lag, mdl in models.items()}


@settings(max_examples=30)
@given(lag=st.booleans(), x=st.floats(0.0, 0.2), v=st.floats(-1.0, 1.0), p=st.floats(0.3e5, 6e5),
       T=st.floats(200.0, 500.0), a=st.floats(-1.0, 1.0), u=st.floats(-1.0, 1.0),
       fh=st.floats(-300.0, 300.0), fe=st.floats(-300.0, 300.0), t=st.floats(0.0, 10.0))
def test_nlsys_matches_evaluate(nl_models, lag, x, v, p, T, a, u, fh, fe, t):
    model, sys = nl_models[lag]
    P = model.params.copy()
    plant.PARAMS.view(P).human_model = human.EXTERNAL
    y = plant.initial_state(x, v, p, T, a, P)
    idx = [plant.X, plant.V, plant.M, plant.TEMP] + ([plant.SPOOL] if lag else [])
    dy, out = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS)
    plant.evaluate(t, y, plant.inputs(u, Fh=fh, Fe=fe), P, model.human_profile, model.environment, dy, out)
    xs, us = y[idx], np.array([u, fh, fe])
    assert sys.nstates == len(idx) and sys.ninputs == 3 and sys.noutputs == 5
    np.testing.assert_array_equal(np.asarray(sys.updfcn(t, xs, us, {})), dy[idx])
    np.testing.assert_array_equal(np.asarray(sys.outfcn(t, xs, us, {})),
                                  [x, v, out[plant.O_P], T, out[plant.O_FA]])
    assert out[plant.O_FH] == fh


@pytest.mark.parametrize("heat", ["adiabatic", "conductive"])
def test_linearize_at_equilibrium(heat):
    control = pytest.importorskip("control")
    code, K = HEAT[heat]
    model = make_model(heat=code, K=K)
    sys = plant.to_nlsys(model)
    x0, p0 = 0.08, 3e5
    y = plant.initial_state(x0, 0.0, p0, T0, 0.0, model.params)
    Fa = p0 * A1 - PATM * A1
    xeq = y[[plant.X, plant.V, plant.M, plant.TEMP]]
    ueq = np.array([0.0, -Fa, 0.0])  # the human holds the piston against the air
    assert np.abs(sys.updfcn(0.0, xeq, ueq, {})).max() <= 1e-9 * Fa / MP
    lin = control.linearize(sys, xeq, ueq)
    A, B, C, D = (np.asarray(M) for M in (lin.A, lin.B, lin.C, lin.D))
    assert A.shape == (4, 4) and B.shape == (4, 3) and C.shape == (5, 4) and D.shape == (5, 3)
    for M in (A, B, C, D):
        assert np.all(np.isfinite(M))
    assert A[plant.X, plant.V] == pytest.approx(1.0, rel=1e-6)
    assert B[plant.V, 1] == pytest.approx(1.0 / MP, rel=1e-5)  # dv/dt per N of Fh
    length = L0 + x0
    assert A[plant.V, plant.X] == pytest.approx(-p0 * A1 / (length * MP), rel=1e-4)
    if heat == "adiabatic":
        # closed adiabatic chamber: a pneumatic spring gamma p A1 / (L0 + x)
        w = np.sqrt(1.4 * p0 * A1 / (length * MP))
        ev = np.linalg.eigvals(A)
        assert np.max(np.abs(ev.imag)) == pytest.approx(w, rel=1e-3)
        assert np.max(np.abs(ev.real)) <= 1e-3 * w


# --- determinism ------------------------------------------------------------------------

def test_integration_is_deterministic():
    model = make_model(heat=chamber.WALL, K=200.0, viscous=20.0, coulomb=5.0,
                       env=[[environment.WALL, 0.15, 1e5, 50.0]],
                       force=("sine", {"amplitude": 80.0, "frequency": 3.0, "offset": -100.0}))
    y0 = plant.initial_state(0.05, 0.0, 2.5e5, 310.0, 0.0, model.params)
    cmds = _random_commands(21, 150)
    Y1 = run(model, y0, cmds)
    Y2 = run(model, y0.copy(), cmds.copy())
    assert np.array_equal(Y1, Y2)
    assert Y1.tobytes() == Y2.tobytes()


# --- unphysical trial states (docs/physics.md §9) ----------------------------------------------

def _evaluate_at(x, m, T, u, v=0.3):
    model = make_model(heat=chamber.CONDUCTIVE, K=1.0, viscous=10.0, coulomb=2.0)
    y = np.zeros(plant.N_STATES)
    y[plant.X], y[plant.V], y[plant.M], y[plant.TEMP] = x, v, m, T
    dy, out = np.full(plant.N_STATES_SINGLE, np.nan), np.full(plant.N_OUTPUTS, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy warning here is a raise under -W error
        plant.evaluate(0.0, y, plant.inputs(u), model.params, model.human_profile, model.environment, dy, out)
    return dy, out


@pytest.mark.parametrize("m,T,u", [(-1e-4, 300.0, 0.5), (0.0, 0.0, -0.5), (1e-4, -10.0, 0.5),
                                   (1e-4, 0.0, 0.0), (-1e-4, -10.0, -1.0)])
def test_evaluate_finite_at_non_positive_mass_or_temperature(m, T, u):
    dy, out = _evaluate_at(0.05, m, T, u)
    assert np.all(np.isfinite(dy)) and np.all(np.isfinite(out))


@pytest.mark.parametrize("x,u", [(-L0, 0.0), (-2 * L0, 0.0), (-2 * L0, 0.5), (-2 * L0, -0.5)])
def test_evaluate_finite_through_the_dead_volume(x, u):
    """Regression: Pi_flow used the unguarded x, so log(L0 + x) gave NaN/-inf (and a numpy
    RuntimeWarning) at L0 + x <= 0 even with the valve shut (0 * nan)."""
    dy, out = _evaluate_at(x, 1e-4, 300.0, u)
    assert np.all(np.isfinite(dy)) and np.all(np.isfinite(out))

"""Invariants of the pure physics kernels (docs/physics.md §2-§8) and of the time profiles.

Properties are checked with hypothesis over physically valid random states: m > 0,
T in 150..900 K, L0 + x > 0, pressures 0.2..10 bar, any F0 = Patm Ap > 0.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from scipy import integrate

from amplifier import profiles
from amplifier.physics import chamber, gas, mechanics, storage, valve

R = gas.R_AIR
PATM = 101325.0


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False)


# --- random chamber states --------------------------------------------------------------

@st.composite
def states(draw, T=None, gamma=None):
    """A physically valid chamber state with its parameters, as a dict (SI units)."""
    g = draw(fl(1.2, 1.67)) if gamma is None else gamma
    T0 = draw(fl(250.0, 320.0))
    TT = draw(fl(150.0, 900.0)) if T is None else (T0 if T == "T0" else T)
    p = draw(fl(0.2e5, 10e5))
    bore = draw(fl(0.01, 0.1))
    A1 = math.pi * bore ** 2 / 4.0
    L0 = draw(fl(1e-4, 0.05))
    length = draw(fl(1e-3, 0.5))  # L0 + x > 0
    x = length - L0
    F0 = PATM * A1 * draw(fl(0.05, 3.0))  # any F0 > 0 (Ap may differ from A1)
    m = p * A1 * (L0 + x) / (R * TT)
    return dict(m=m, T=TT, x=x, p=p, A1=A1, L0=L0, F0=F0, T0=T0, gamma=g, bore=bore)


def kw_ex(s):
    return dict(R=R, gamma=s["gamma"], T0=s["T0"], F0=s["F0"], L0=s["L0"])


def W_ex(s, m=None, T=None, x=None):
    return float(storage.exergy(s["m"] if m is None else m, s["T"] if T is None else T,
                                s["x"] if x is None else x, **kw_ex(s)))


def W_adb(s):
    return float(storage.adiabatic(s["m"], s["T"], s["x"], R=R, gamma=s["gamma"],
                                   F0=s["F0"], L0=s["L0"]))


def W_iso(s):
    return float(storage.isothermal(s["m"], s["T"], s["x"], R=R, F0=s["F0"], L0=s["L0"]))


def energy_scale(s):
    """Magnitude of the terms the storage functions are made of, J."""
    cv = R / (s["gamma"] - 1.0)
    m, T, T0, F0 = s["m"], s["T"], s["T0"], s["F0"]
    length = s["L0"] + s["x"]
    lbar = m * R * T0 / F0
    return m * cv * (T + T0) + m * R * (T + T0) + F0 * (length + lbar)


# --- storage functions (§7) -------------------------------------------------------------

@given(states())
def test_storage_functions_non_negative_and_exergy_dominates_adiabatic(s):
    E = energy_scale(s)
    wex, wadb, wiso = W_ex(s), W_adb(s), W_iso(s)
    assert wex >= -1e-9 * E
    assert wadb >= -1e-9 * E
    assert wiso >= -1e-9 * E
    assert wex >= wadb - 1e-9 * E


@given(states(T="T0"))
def test_exergy_equals_isothermal_storage_at_ambient_temperature(s):
    assert W_ex(s) == pytest.approx(W_iso(s), rel=1e-9, abs=1e-9 * energy_scale(s))


@given(states(T="T0"))
def test_exergy_vanishes_at_dead_state(s):
    lbar = s["m"] * R * s["T0"] / s["F0"]
    s = dict(s, x=lbar - s["L0"])
    assert abs(W_ex(s)) <= 1e-9 * energy_scale(s)
    assert abs(W_iso(s)) <= 1e-9 * energy_scale(s)


@given(states())
def test_adiabatic_and_isothermal_storage_vanish_at_their_equilibria(s):
    # force equilibrium P A1 = F0 at the current (m, T): L0 + x = m R T / F0
    leq = s["m"] * R * s["T"] / s["F0"]
    s = dict(s, x=leq - s["L0"])
    E = energy_scale(s)
    assert abs(W_adb(s)) <= 1e-9 * E
    assert abs(W_iso(s)) <= 1e-9 * E


def _work(m, T_of_L, F0, a, b):
    """Work ``int_a^b (m R T(L)/L - F0) dL`` (= int (P A1 - F0) dx), in log(L) to keep quad accurate."""
    def integrand(s):
        L = math.exp(s)
        return (m * R * T_of_L(L) / L - F0) * L
    with warnings.catch_warnings():  # the assertion judges the accuracy, not quad's estimate
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        val, err = integrate.quad(integrand, math.log(a), math.log(b), epsabs=0.0, epsrel=1e-11,
                                  limit=200)
    return val


@given(states())
def test_adiabatic_then_isothermal_walk_reproduces_exergy(s):
    g, m, T, T0, F0 = s["gamma"], s["m"], s["T"], s["T0"], s["F0"]
    L = s["L0"] + s["x"]
    # adiabat T L^(gamma-1) = const down (or up) to T0, then isotherm at T0 to equilibrium
    L1 = L * (T / T0) ** (1.0 / (g - 1.0))
    lbar = m * R * T0 / F0
    w1 = _work(m, lambda l: T * (L / l) ** (g - 1.0), F0, L, L1)
    w2 = _work(m, lambda l: T0, F0, L1, lbar)
    scale = energy_scale(s) + F0 * L1
    assert w1 + w2 == pytest.approx(W_ex(s), rel=1e-6, abs=1e-9 * scale)


@given(states())
def test_adiabatic_walk_reproduces_adiabatic_storage(s):
    g, m, T, F0 = s["gamma"], s["m"], s["T"], s["F0"]
    L = s["L0"] + s["x"]
    la = (m * R * T * L ** (g - 1.0) / F0) ** (1.0 / g)
    w = _work(m, lambda l: T * (L / l) ** (g - 1.0), F0, L, la)
    assert w == pytest.approx(W_adb(s), rel=1e-6, abs=1e-9 * (energy_scale(s) + F0 * la))


@given(states())
def test_specific_exergy_is_mass_derivative_of_exergy(s):
    m = s["m"]
    h = 1e-5 * m
    num = (W_ex(s, m=m + h) - W_ex(s, m=m - h)) / (2 * h)
    em = float(storage.specific_exergy(m, s["T"], s["x"], **kw_ex(s)))
    assert em == pytest.approx(num, rel=1e-6, abs=1e-8 * energy_scale(s) / m)


def test_storage_functions_broadcast_over_arrays():
    m = np.array([1e-4, 2e-4, 3e-4])
    T = np.array([250.0, 293.15, 400.0])
    x = np.array([0.01, 0.05, 0.1])
    kw = dict(R=R, F0=PATM * 1e-3, L0=0.01)
    wex = storage.exergy(m, T, x, gamma=1.4, T0=293.15, **kw)
    for i in range(3):
        assert wex[i] == storage.exergy(m[i], T[i], x[i], gamma=1.4, T0=293.15, **kw)
    assert storage.adiabatic(m, T, x, gamma=1.4, **kw).shape == (3,)
    assert storage.isothermal(m, T, x, **kw).shape == (3,)


# --- exergy power flow (§8) -------------------------------------------------------------

@st.composite
def flow_cases(draw, isothermal=False):
    s = draw(states(T="T0" if isothermal else None))
    kind = draw(st.sampled_from(["in", "out", "both", "none"]))
    mdot_in = draw(fl(0.0, 1e-2)) if kind in ("in", "both") else 0.0
    mdot_out = draw(fl(0.0, 1e-2)) if kind in ("out", "both") else 0.0
    return dict(s, mdot_in=mdot_in, mdot_out=mdot_out, T_in=draw(fl(200.0, 600.0)),
                Kh=draw(fl(0.0, 20.0)), v=draw(fl(-3.0, 3.0)), isothermal=isothermal)


def _check_exergy_rate(c):
    m, T, x, v, T0, g, A1, L0 = c["m"], c["T"], c["x"], c["v"], c["T0"], c["gamma"], c["A1"], c["L0"]
    dm, dT, Q = chamber.balance(m, T, x, v, c["mdot_in"], c["mdot_out"], c["T_in"], c["Kh"],
                                c["isothermal"], T0, A1, L0, R, g)
    L = L0 + x
    hm, hT, hx = 1e-6 * m, 1e-6 * T, 1e-6 * L
    dWdm = (W_ex(c, m=m + hm) - W_ex(c, m=m - hm)) / (2 * hm)
    dWdT = (W_ex(c, T=T + hT) - W_ex(c, T=T - hT)) / (2 * hT)
    dWdx = (W_ex(c, x=x + hx) - W_ex(c, x=x - hx)) / (2 * hx)
    chain = dWdm * dm + dWdT * dT + dWdx * v
    p = m * R * T / (A1 * L)
    Fa = mechanics.actuator_force(p, A1, PATM, c["F0"] / PATM)
    pi = float(storage.flow_exergy_power(c["mdot_in"], c["mdot_out"], c["T_in"], m, T, x,
                                         **kw_ex(c)))
    qex = float(storage.heat_exergy_power(Q, T, T0))
    books = -Fa * v + pi + qex
    E = energy_scale(c)
    scale = (abs(dm) * E / m + abs(dT) * E / T + abs(v) * E / L + abs(Fa * v) + abs(pi)
             + abs(qex))
    assert chain == pytest.approx(books, rel=1e-7, abs=1e-7 * scale)


@given(flow_cases())
def test_exergy_rate_along_chamber_dynamics_matches_three_ports(c):
    _check_exergy_rate(c)


@given(flow_cases(isothermal=True))
def test_exergy_rate_along_isothermal_dynamics_matches_three_ports(c):
    _check_exergy_rate(c)


@given(fl(1.0, 2000.0), fl(0.0, 100.0), fl(150.0, 900.0), fl(250.0, 320.0))
@example(300.0, 5.0, 293.15, 293.15)
def test_heat_transfer_only_destroys_exergy(T, Kh, T0_unused, T0):
    Q = Kh * (T0 - T)
    qex = storage.heat_exergy_power(Q, T, T0)
    assert qex <= 0.0
    assert qex == pytest.approx(-Kh * (T - T0) ** 2 / T, rel=1e-9, abs=1e-12)


# --- chamber balance (§4) ---------------------------------------------------------------

@given(flow_cases())
def test_balance_matches_temperature_form_of_physics_md(c):
    m, T, x, v, g, L0 = c["m"], c["T"], c["x"], c["v"], c["gamma"], c["L0"]
    dm, dT, Q = chamber.balance(m, T, x, v, c["mdot_in"], c["mdot_out"], c["T_in"], c["Kh"],
                                False, c["T0"], c["A1"], L0, R, g)
    cv = R / (g - 1.0)
    ref = (c["mdot_in"] * (g * c["T_in"] - T) / m - c["mdot_out"] * (g - 1.0) * T / m
           - (g - 1.0) * T * v / (L0 + x) + Q / (m * cv))
    assert dm == c["mdot_in"] - c["mdot_out"]
    assert Q == c["Kh"] * (c["T0"] - T)
    rates = (abs(c["mdot_in"]) * g * (c["T_in"] + T) + c["mdot_out"] * g * T) / m \
        + g * T * abs(v) / (L0 + x) + abs(Q) / (m * cv)
    assert dT == pytest.approx(ref, rel=1e-9, abs=1e-12 * rates)


@given(flow_cases())
def test_isothermal_balance_holds_temperature(c):
    m, T, x, v = c["m"], c["T"], c["x"], c["v"]
    dm, dT, Q = chamber.balance(m, T, x, v, c["mdot_in"], c["mdot_out"], c["T_in"], math.inf,
                                True, c["T0"], c["A1"], c["L0"], R, c["gamma"])
    assert dT == 0.0
    assert dm == c["mdot_in"] - c["mdot_out"]
    # the heat is exactly what cancels the energy balance
    cv = R / (c["gamma"] - 1.0)
    work = (c["mdot_in"] * (c["gamma"] * cv * c["T_in"] - cv * T) - c["mdot_out"] * R * T
            - m * R * T * v / (c["L0"] + x))
    assert Q == pytest.approx(-work, rel=1e-12, abs=1e-9)


@given(states(), fl(1e-6, 50.0))
def test_closed_chamber_at_rest_relaxes_towards_ambient(s, Kh):
    dm, dT, Q = chamber.balance(s["m"], s["T"], s["x"], 0.0, 0.0, 0.0, 300.0, Kh, False,
                                s["T0"], s["A1"], s["L0"], R, s["gamma"])
    assert dm == 0.0
    assert np.sign(dT) == np.sign(s["T0"] - s["T"])
    assert Q == Kh * (s["T0"] - s["T"])


@given(fl(0.0, 2.0), fl(0.01, 0.1), fl(1e-4, 0.05), fl(1.0, 1e4), st.sampled_from(
    [chamber.ADIABATIC, chamber.CONDUCTIVE, chamber.WALL, chamber.ISOTHERMAL]))
def test_conductance_models(x, bore, L0, k, model):
    A1 = math.pi * bore ** 2 / 4
    Kh = chamber.conductance(model, k, x, A1, bore, L0)
    expected = {chamber.ADIABATIC: 0.0, chamber.CONDUCTIVE: k,
                chamber.WALL: k * (2 * A1 + math.pi * bore * (L0 + x)),
                chamber.ISOTHERMAL: math.inf}[model]
    assert Kh == pytest.approx(expected, rel=1e-12)
    assert Kh >= 0.0


# --- valve (§3) -------------------------------------------------------------------------

def test_critical_ratio_of_air():
    assert valve.critical_ratio(1.4) == pytest.approx(0.528, abs=5e-4)
    assert valve.critical_ratio(1.4) == pytest.approx(0.5282817877171742, rel=1e-12)


@st.composite
def orifices(draw):
    g = draw(fl(1.2, 1.67))
    return dict(pu=draw(fl(0.2e5, 10e5)), Tu=draw(fl(150.0, 900.0)), area=draw(fl(1e-8, 1e-4)),
                Cf=draw(fl(0.3, 1.0)), gamma=g, pcr=valve.critical_ratio(g))


def orifice_at(o, r):
    return valve.orifice_flow(o["pu"], r * o["pu"], o["Tu"], o["area"], o["Cf"], o["gamma"], R,
                              o["pcr"])


def test_choked_flow_function_of_air():
    """0.5787 for air (docs/physics.md §3, P5); it is the unchoked flow function at the critical ratio."""
    assert valve.choked_flow_function(1.4) == pytest.approx(0.578704, abs=1e-6)
    r = valve.critical_ratio(1.4)
    unchoked = math.sqrt(2.0 / 0.4 * (r ** (2 / 1.4) - r ** (2.4 / 1.4)))
    assert valve.choked_flow_function(1.4) == pytest.approx(unchoked, rel=1e-12)


@given(orifices(), fl(0.0, 1.0))
def test_precomputed_choked_flow_function_gives_the_same_flow(o, r):
    """The ``psi`` that the plant passes (once per model) changes nothing but the cost."""
    psi = valve.choked_flow_function(o["gamma"])
    given_psi = valve.orifice_flow(o["pu"], r * o["pu"], o["Tu"], o["area"], o["Cf"], o["gamma"],
                                   R, o["pcr"], valve.R_LAMINAR, psi)
    assert given_psi == orifice_at(o, r)


@st.composite
def isos(draw):
    return dict(pu=draw(fl(0.2e5, 10e5)), Tu=draw(fl(150.0, 900.0)), C=draw(fl(1e-10, 1e-7)),
                b=draw(fl(0.1, 0.6)), scale=draw(fl(0.01, 1.0)))


def iso_at(o, r):
    return valve.iso6358_flow(o["pu"], r * o["pu"], o["Tu"], o["C"], o["b"], o["scale"])


def _continuous_at(f, r0, rel=1e-9, d=1e-13):
    left, right = f(r0 * (1 - d)), f(r0 * (1 + d))
    at = f(r0)
    assert left == pytest.approx(right, rel=rel)
    assert at == pytest.approx(left, rel=rel)


@given(orifices())
def test_orifice_flow_continuous_at_critical_ratio_and_laminar_boundary(o):
    _continuous_at(lambda r: orifice_at(o, r), o["pcr"])
    _continuous_at(lambda r: orifice_at(o, r), valve.R_LAMINAR)
    # the choked branch meets the subsonic formula of docs/physics.md §3
    g, Tu = o["gamma"], o["Tu"]
    r = o["pcr"]
    sub = o["Cf"] * o["area"] * o["pu"] * math.sqrt(2 * g / ((g - 1) * R * Tu)) * math.sqrt(
        r ** (2 / g) - r ** ((g + 1) / g))
    assert orifice_at(o, r) == pytest.approx(sub, rel=1e-9)


@given(isos())
def test_iso6358_flow_continuous_at_critical_ratio_and_laminar_boundary(o):
    _continuous_at(lambda r: iso_at(o, r), o["b"])
    _continuous_at(lambda r: iso_at(o, r), valve.R_LAMINAR)


@given(orifices(), isos())
def test_valve_flows_vanish_at_equal_pressures_and_reverse_orientation(o, i):
    assert orifice_at(o, 1.0) == 0.0
    assert iso_at(i, 1.0) == 0.0
    assert orifice_at(o, 1.5) == 0.0
    assert iso_at(i, 1.5) == 0.0
    assert orifice_at(o, 0.5) > 0.0
    assert iso_at(i, 0.5) > 0.0


@given(orifices(), isos(), fl(0.0, 1.0), fl(0.0, 1.0))
@example(dict(pu=5e5, Tu=293.15, area=1e-6, Cf=0.8, gamma=1.4, pcr=valve.critical_ratio(1.4)),
         dict(pu=5e5, Tu=293.15, C=1e-8, b=0.3, scale=1.0), 0.9989, 0.9991)
def test_valve_flows_monotone_non_increasing_in_pressure_ratio(o, i, r1, r2):
    lo, hi = min(r1, r2), max(r1, r2)
    fo_lo, fo_hi = orifice_at(o, lo), orifice_at(o, hi)
    fi_lo, fi_hi = iso_at(i, lo), iso_at(i, hi)
    assert fo_lo >= fo_hi * (1 - 1e-12)
    assert fi_lo >= fi_hi * (1 - 1e-12)
    assert fo_hi >= 0.0 and fi_hi >= 0.0


def test_valve_flows_monotone_on_a_fine_grid():
    o = dict(pu=6e5, Tu=293.15, area=2e-6, Cf=0.8, gamma=1.4, pcr=valve.critical_ratio(1.4))
    i = dict(pu=6e5, Tu=293.15, C=1e-8, b=0.3, scale=1.0)
    r = np.concatenate([np.linspace(0.0, 1.0, 20001), np.linspace(0.998, 1.0, 2001)])
    r.sort()
    fo = np.array([orifice_at(o, ri) for ri in r])
    fi = np.array([iso_at(i, ri) for ri in r])
    assert np.all(np.diff(fo) <= 1e-12 * fo.max())
    assert np.all(np.diff(fi) <= 1e-12 * fi.max())
    assert fo[-1] == 0.0 and fi[-1] == 0.0


@st.composite
def ports(draw):
    model = draw(st.sampled_from([0, 1]))
    g = draw(fl(1.2, 1.67))
    if model == 0:
        c1, c2 = draw(fl(0.3, 1.0)), draw(fl(1e-8, 1e-4))
    else:
        c1, c2 = draw(fl(1e-10, 1e-7)), draw(fl(0.1, 0.6))
    return dict(model=model, c1=c1, c2=c2, gamma=g, pcr=valve.critical_ratio(g),
                opening=draw(st.one_of(st.just(0.0), fl(1e-6, 1.0))))


def port(c, ps, Ts, pc, Tc, opening=None):
    return valve.port_flow(ps, Ts, pc, Tc, c["opening"] if opening is None else opening,
                           c["model"], c["c1"], c["c2"], c["gamma"], R, c["pcr"])


@given(ports(), fl(0.2e5, 10e5), fl(0.2e5, 10e5), fl(150.0, 900.0), fl(150.0, 900.0))
def test_port_flow_antisymmetric_under_swapping_source_and_chamber(c, p1, p2, T1, T2):
    q = port(c, p1, T1, p2, T2)
    q_swapped = port(c, p2, T2, p1, T1)
    assert q == -q_swapped  # swapping both pressure and temperature: exact mirror
    q_eq, q_eq_swapped = port(c, p1, T1, p2, T1), port(c, p2, T1, p1, T1)
    assert q_eq == -q_eq_swapped
    if c["opening"] > 0.0 and p1 != p2:
        assert np.sign(q_eq) == np.sign(p1 - p2)
    else:
        assert q_eq == 0.0
    # flow is proportional to the opening (docs/physics.md §3: area u Amax)
    full = port(c, p1, T1, p2, T2, opening=1.0)
    assert q == pytest.approx(c["opening"] * full, rel=1e-12, abs=0.0)


@st.composite
def valve_cases(draw):
    c = draw(ports())
    return dict(c, a=draw(st.one_of(fl(-1.5, 1.5), st.sampled_from([-1.0, 0.0, 1.0]))),
                p=draw(fl(0.2e5, 10e5)), T=draw(fl(150.0, 900.0)), ps=draw(fl(2e5, 10e5)),
                Ts=draw(fl(250.0, 350.0)), patm=draw(fl(0.8e5, 1.1e5)), T0=draw(fl(250.0, 320.0)))


def three_way(c, a):
    return valve.three_way(a, c["p"], c["T"], c["ps"], c["Ts"], c["patm"], c["T0"], c["model"],
                           c["c1"], c["c2"], c["gamma"], R, c["pcr"])


@given(valve_cases())
def test_three_way_flows_non_negative_and_one_sided(c):
    mi, mo, Tin = three_way(c, c["a"])
    assert mi >= 0.0 and mo >= 0.0
    assert mi == 0.0 or mo == 0.0
    assert Tin == (c["Ts"] if c["a"] >= 0.0 else c["T0"])
    if c["a"] == 0.0:
        assert mi == 0.0 and mo == 0.0
    # direction: towards the lower pressure of the connected port
    if c["a"] > 0.0:
        assert (mi > 0.0) == (c["p"] < c["ps"]) and (mo > 0.0) == (c["p"] > c["ps"])
    if c["a"] < 0.0:
        assert (mi > 0.0) == (c["p"] < c["patm"]) and (mo > 0.0) == (c["p"] > c["patm"])
    # the spool saturates at |a| = 1
    if abs(c["a"]) > 1.0:
        assert three_way(c, math.copysign(1.0, c["a"])) == (mi, mo, Tin)


@given(valve_cases(), fl(-1.0, 1.0), fl(-1.0, 1.0))
def test_opening_for_flow_inverts_three_way(c, frac, a_probe):
    # a requested flow of the size the valve can deliver (sometimes more)
    full_in = port(c, c["ps"], c["Ts"], c["p"], c["T"], opening=1.0)
    full_out = -port(c, c["patm"], c["T0"], c["p"], c["T"], opening=1.0)
    mdot = 1.2 * frac * (full_in if frac > 0 else full_out)
    a = valve.opening_for_flow(mdot, c["p"], c["T"], c["ps"], c["Ts"], c["patm"], c["T0"],
                               c["model"], c["c1"], c["c2"], c["gamma"], R, c["pcr"])
    assert -1.0 <= a <= 1.0
    mi, mo, _ = three_way(c, a)
    net = mi - mo
    if mdot == 0.0:
        assert a == 0.0
    elif 0.0 < abs(a) < 1.0:
        assert np.sign(a) == np.sign(mdot)
        assert net == pytest.approx(mdot, rel=1e-12)
    elif abs(a) == 1.0:  # saturated: full opening and still not more than asked
        assert np.sign(a) == np.sign(mdot)
        assert np.sign(net) == np.sign(mdot) or net == 0.0
        assert abs(net) <= abs(mdot) * (1 + 1e-12)
    else:  # a == 0 with mdot != 0: the flow is not reachable from that port
        assert (mdot > 0 and c["p"] >= c["ps"]) or (mdot < 0 and c["p"] <= c["patm"])
    # and the inverse of an actual three-way flow recovers the opening
    mi, mo, _ = three_way(c, a_probe)
    net = mi - mo
    if net != 0.0 and ((a_probe > 0) == (net > 0)):
        a2 = valve.opening_for_flow(net, c["p"], c["T"], c["ps"], c["Ts"], c["patm"], c["T0"],
                                    c["model"], c["c1"], c["c2"], c["gamma"], R, c["pcr"])
        assert a2 == pytest.approx(a_probe, rel=1e-12)


# --- mechanics (§5) ---------------------------------------------------------------------

@given(fl(-10.0, 10.0), fl(0.0, 1e4), fl(0.0, 1e3), fl(1e-6, 1.0))
@example(0.0, 100.0, 50.0, 1e-3)
@example(-1e-300, 100.0, 50.0, 1e-3)
def test_friction_never_adds_power(v, c, Fc, vs):
    f = mechanics.friction(v, c, Fc, vs)
    assert f * v <= 0.0
    assert f == pytest.approx(-(c * v + Fc * math.tanh(v / vs)), rel=1e-12, abs=1e-300)


@given(fl(-0.5, 0.7), fl(-10.0, 10.0), fl(0.01, 0.5), fl(0.0, 1e8), fl(0.0, 1e5))
@example(0.0, -5.0, 0.2, 1e6, 2000.0)
@example(0.2, 5.0, 0.2, 1e6, 2000.0)
def test_end_stop_never_pulls(x, v, stroke, k, c):
    f = mechanics.end_stop(x, v, stroke, k, c)
    if x < 0.0:
        assert f >= 0.0
        assert f == max(0.0, -k * x - c * v)
    elif x > stroke:
        assert f <= 0.0
        assert f == -max(0.0, k * (x - stroke) + c * v)
    else:
        assert f == 0.0


@given(fl(0.2e5, 10e5), fl(1e-4, 1e-2), fl(0.8e5, 1.1e5), fl(0.1, 1.0))
def test_actuator_force(p, A1, patm, ratio):
    Ap = ratio * A1
    assert mechanics.actuator_force(p, A1, patm, Ap) == pytest.approx(p * A1 - patm * Ap, rel=1e-12)
    assert mechanics.actuator_force(patm, A1, patm, A1) == 0.0


@given(fl(1e-6, 1.0), fl(150.0, 900.0), fl(1e-6, 1e-2))
def test_ideal_gas_round_trip(m, T, V):
    p = gas.pressure(m, T, V, R)
    assert gas.mass(p, T, V, R) == pytest.approx(m, rel=1e-12)
    assert gas.cp(R, 1.4) - gas.cv(R, 1.4) == pytest.approx(R, rel=1e-12)
    assert gas.cp(R, 1.4) / gas.cv(R, 1.4) == pytest.approx(1.4, rel=1e-12)


# --- profiles ---------------------------------------------------------------------------

def _fd(code, t, h=1e-6):
    return (profiles.evaluate(code, t + h)[0] - profiles.evaluate(code, t - h)[0]) / (2 * h)


@given(fl(-100.0, 100.0), fl(0.01, 20.0), fl(-50.0, 50.0), fl(-math.pi, math.pi), fl(0.0, 5.0))
def test_sine_derivative(a, f, off, ph, t):
    code = profiles.encode("sine", {"amplitude": a, "frequency": f, "offset": off, "phase": ph})
    val, der = profiles.evaluate(code, t)
    assert val == pytest.approx(off + a * math.sin(2 * math.pi * f * t + ph), rel=1e-12, abs=1e-9)
    w = 2 * math.pi * f
    assert der == pytest.approx(_fd(code, t), rel=1e-6, abs=1e-6 * abs(a) * w + 1e-8 * (1 + abs(a) + abs(off)))


@given(fl(-100.0, 100.0), fl(-100.0, 100.0), fl(0.0, 2.0), fl(0.01, 3.0), fl(0.0, 1.0))
def test_ramp_derivative_inside_and_constant_outside(y0, y1, t0, dur, frac):
    t1 = t0 + dur
    code = profiles.encode("ramp", {"start": y0, "end": y1, "t_start": t0, "t_end": t1})
    h = 1e-7 * dur
    t = t0 + 2 * h + frac * (dur - 4 * h)
    val, der = profiles.evaluate(code, t)
    slope = (y1 - y0) / dur
    assert der == pytest.approx(slope, rel=1e-12, abs=1e-12)
    assert der == pytest.approx(_fd(code, t, h), rel=1e-5, abs=1e-5 * (abs(y0) + abs(y1)) / dur + 1e-12)
    assert profiles.evaluate(code, t0 - 1.0) == (y0, 0.0)
    assert profiles.evaluate(code, t1 + 1.0) == (y1, 0.0)
    assert profiles.evaluate(code, t0)[0] == y0
    assert profiles.evaluate(code, t1)[0] == pytest.approx(y1, abs=1e-12 * (1 + abs(y1)))


@given(fl(0.1, 100.0), fl(0.01, 5.0), fl(0.01, 20.0), fl(0.1, 5.0), fl(-10.0, 10.0), fl(0.0, 10.0))
def test_chirp_derivative_and_continuity(a, f0, f1, dur, off, t):
    code = profiles.encode("chirp", {"amplitude": a, "f0": f0, "f1": f1, "duration": dur,
                                     "offset": off})
    assume(abs(t - dur) > 1e-4)
    val, der = profiles.evaluate(code, t)
    fmax = max(f0, f1)
    assert abs(val - off) <= a * (1 + 1e-12)
    assert der == pytest.approx(_fd(code, t), rel=1e-5, abs=1e-5 * a * 2 * math.pi * fmax + 1e-8 * (1 + a + abs(off)))
    # continuous value and derivative at the end of the sweep
    before, after = profiles.evaluate(code, dur * (1 - 1e-12)), profiles.evaluate(code, dur * (1 + 1e-12))
    assert before[0] == pytest.approx(after[0], abs=1e-8 * a)
    assert before[1] == pytest.approx(after[1], abs=1e-8 * a * 2 * math.pi * fmax)


@st.composite
def tables(draw):
    n = draw(st.integers(2, 8))
    dts = draw(st.lists(fl(0.01, 1.0), min_size=n - 1, max_size=n - 1))
    t_first = draw(fl(-1.0, 1.0))
    ts = np.concatenate([[t_first], t_first + np.cumsum(dts)])
    vs = np.array(draw(st.lists(fl(-100.0, 100.0), min_size=n, max_size=n)))
    return ts, vs


@given(tables(), st.integers(0, 6), fl(0.0, 1.0))
def test_table_derivative_inside_segment_and_hold_at_ends(tab, seg, frac):
    ts, vs = tab
    seg = seg % (len(ts) - 1)
    code = profiles.encode("table", {}, (ts, vs))
    dt = ts[seg + 1] - ts[seg]
    h = 1e-7 * dt
    t = ts[seg] + 2 * h + frac * (dt - 4 * h)
    val, der = profiles.evaluate(code, t)
    slope = (vs[seg + 1] - vs[seg]) / dt
    assert der == pytest.approx(slope, rel=1e-9, abs=1e-9)
    assert der == pytest.approx(_fd(code, t, h), rel=1e-5, abs=1e-5 * np.abs(vs).max() / dt + 1e-9)
    assert val == pytest.approx(vs[seg] + slope * (t - ts[seg]), rel=1e-9, abs=1e-9)
    assert profiles.evaluate(code, ts[0] - 1.0) == (vs[0], 0.0)
    assert profiles.evaluate(code, ts[-1] + 1.0) == (vs[-1], 0.0)
    for ti, vi in zip(ts, vs):  # passes through its points
        assert profiles.evaluate(code, ti)[0] == pytest.approx(vi, abs=1e-9 * (1 + abs(vi)))


@given(fl(-100.0, 100.0), fl(-100.0, 100.0), fl(-1.0, 5.0))
def test_step_switches_at_its_time(before, after, time):
    code = profiles.encode("step", {"before": before, "after": after, "time": time})
    assert profiles.evaluate(code, time) == (after, 0.0)
    assert profiles.evaluate(code, np.nextafter(time, -np.inf)) == (before, 0.0)
    assert profiles.evaluate(code, time - 1.0) == (before, 0.0)
    assert profiles.evaluate(code, time + 1.0) == (after, 0.0)


def test_constant_profile():
    code = profiles.encode("constant", {"value": 3.5})
    assert profiles.evaluate(code, 0.0) == (3.5, 0.0)
    assert profiles.evaluate(code, 1e3) == (3.5, 0.0)


# --- venting and the exergy tank (docs/physics.md §6a) ---------------------------------------

@given(states(gamma=1.4), valve_cases())
def test_venting_never_adds_exergy_when_Ap_equals_A1(s, c):
    """With Ap = A1 the dead-state pressure is Patm, so venting makes Pi_flow <= 0."""
    patm, T0 = c["patm"], s["T0"]
    F0 = patm * s["A1"]
    c = dict(c, gamma=1.4, pcr=valve.critical_ratio(1.4), p=s["p"], T=s["T"], T0=T0)
    a = -abs(c["a"]) if c["a"] != 0.0 else -1.0
    mi, mo, Tin = three_way(c, a)
    assert Tin == T0
    pi = float(storage.flow_exergy_power(mi, mo, Tin, s["m"], s["T"], s["x"], R=R, gamma=1.4,
                                         T0=T0, F0=F0, L0=s["L0"]))
    cp = 1.4 * R / 0.4
    assert pi <= 1e-9 * (mi + mo) * cp * (s["T"] + T0)


def test_venting_can_add_exergy_when_Ap_below_A1():
    """Ap < A1: the dead-state pressure is below Patm, so drawing air in can add exergy."""
    A1, L0, x, T0 = 1.2566e-3, 0.01, 0.05, 293.15
    p = 0.9 * PATM
    m = p * A1 * (L0 + x) / (R * T0)
    c = dict(model=0, c1=0.8, c2=2e-6, gamma=1.4, pcr=valve.critical_ratio(1.4), p=p, T=T0,
             ps=6e5, Ts=T0, patm=PATM, T0=T0)
    mi, mo, Tin = three_way(c, -1.0)
    assert mi > 0.0 and mo == 0.0
    pi = storage.flow_exergy_power(mi, mo, Tin, m, T0, x, R=R, gamma=1.4, T0=T0,
                                   F0=PATM * 0.5 * A1, L0=L0)
    assert pi > 0.0

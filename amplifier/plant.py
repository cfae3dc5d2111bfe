"""The plant: inertia, chamber and valve coupled into one state-space model.

States (index constants below): ``x`` m, ``v`` m/s, ``m`` kg, ``T`` K, the spool opening
``a`` (-1..1, a state only with a spool lag), then quadratures integrated with the states so
that the books are kept by the integrator, not by differencing samples (docs/physics.md §8):
``supplied`` J (integral of the supply rate ``s``, §6), ``mech`` J (integral of ``-Fa v``),
``flow`` J (integral of ``Pi_flow``), ``heat`` J (integral of ``Q (1 - T0/T)``, <= 0),
``air_in`` kg (integral of ``mdot_in``), ``friction`` J (integral of ``-Ff v``, >= 0) and
``heat_in`` J (integral of ``Q``).

The physics lives in :mod:`amplifier.physics`; :func:`evaluate` only couples the kernels.
Everything it reads is a flat float array, so a compiled path can reuse it unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amplifier import environment, human
from amplifier.physics import chamber, mechanics, storage, valve

# --- state layout -----------------------------------------------------------------------
X, V, M, TEMP, SPOOL, SUPPLIED, MECH, FLOW, HEAT, AIR_IN, FRICTION, HEAT_IN = range(12)
N_STATES = 12
STATE_NAMES = ("x", "v", "m", "T", "a", "supplied", "mech", "flow", "heat", "air_in",
               "friction", "heat_in")
STATE_UNITS = ("m", "m/s", "kg", "K", "1", "J", "J", "J", "J", "kg", "J", "J")

# --- parameter layout -------------------------------------------------------------------
(P_R, P_GAMMA, P_T0, P_PATM, P_PS, P_TS, P_A1, P_AP, P_BORE, P_L0, P_STROKE, P_HEAT_MODEL,
 P_HEAT_K, P_VISCOUS, P_COULOMB, P_VCOUL, P_STOP_K, P_STOP_C, P_VALVE_MODEL, P_VALVE_C1,
 P_VALVE_C2, P_PCR, P_TAU, P_MP, P_RHO, P_HUMAN_MODEL, P_HUMAN_K, P_HUMAN_B, P_PSI) = range(29)
N_PARAMS = 29
"""``P_PSI`` is :func:`amplifier.physics.valve.choked_flow_function` of ``gamma`` (0: the valve
computes it at every call)."""

# --- output layout ----------------------------------------------------------------------
(O_P, O_FA, O_FH, O_FE, O_FF, O_FSTOP, O_MDOT_IN, O_MDOT_OUT, O_T_IN, O_Q, O_S, O_PI_FLOW,
 O_HEAT_EX, O_ACC, O_A, O_KH) = range(16)
N_OUTPUTS = 16
OUTPUT_NAMES = ("p", "Fa", "Fh", "Fe", "Ff", "Fstop", "mdot_in", "mdot_out", "T_in", "Q",
                "s", "Pi_flow", "heat_exergy", "acc", "spool", "Kh")


@dataclass(frozen=True)
class PlantModel:
    """Everything the right-hand side reads: flat arrays, no Python objects inside.

    Attributes
    ----------
    params : ndarray, shape (N_PARAMS,)
        Scalar parameters, SI units, indexed by the ``P_*`` constants.
    human_profile : ndarray
        Encoded motion (m) or force (N) profile of the human (:mod:`amplifier.profiles`).
    environment : ndarray, shape (n, 4)
        Environment rows (:mod:`amplifier.environment`).
    """

    params: np.ndarray
    human_profile: np.ndarray
    environment: np.ndarray = field(default_factory=lambda: np.zeros((1, 4)))

    def p(self, index: int) -> float:
        """One scalar parameter by its ``P_*`` index."""
        return float(self.params[index])


def evaluate(t: float, y: np.ndarray, u: float, P: np.ndarray, hp: np.ndarray,
             env: np.ndarray, fh_ext: float, fe_ext: float, dy: np.ndarray,
             out: np.ndarray) -> None:
    """Right-hand side and outputs of the plant at time ``t`` s, state ``y``, command ``u``.

    Fills ``dy`` (state derivatives) and ``out`` (the ``O_*`` outputs). ``fh_ext`` and
    ``fe_ext`` N are forces added to the human's and environment's (used by the
    python-control export). Stays finite at unphysical trial states (``m, T <= 0``,
    ``L0 + x <= 0``) so a solver rejects the step instead of raising (docs/physics.md §9).
    """
    R, gamma, T0 = P[P_R], P[P_GAMMA], P[P_T0]
    A1, L0 = P[P_A1], P[P_L0]
    x, v = y[X], y[V]
    m = max(y[M], 1e-300)
    T = max(y[TEMP], 1e-6)
    length = max(L0 + x, 1e-9)
    p = m * R * T / (A1 * length)  # §2, P1

    # valve (§3): the spool follows the command, with a first-order lag if tau > 0
    tau = P[P_TAU]
    a = y[SPOOL] if tau > 0.0 else u
    a = min(max(a, -1.0), 1.0)
    mdot_in, mdot_out, T_in = valve.three_way(
        a, p, T, P[P_PS], P[P_TS], P[P_PATM], T0, int(P[P_VALVE_MODEL]), P[P_VALVE_C1],
        P[P_VALVE_C2], gamma, R, P[P_PCR], P[P_PSI])

    # chamber (§4)
    model = int(P[P_HEAT_MODEL])
    Kh = chamber.conductance(model, P[P_HEAT_K], x, A1, P[P_BORE], L0)
    dm, dT, Q = chamber.balance(m, T, x, v, mdot_in, mdot_out, T_in, Kh,
                                model == chamber.ISOTHERMAL, T0, A1, L0, R, gamma)

    # mechanics (§5)
    Fa = mechanics.actuator_force(p, A1, P[P_PATM], P[P_AP])
    Fh = human.force(int(P[P_HUMAN_MODEL]), P[P_HUMAN_K], P[P_HUMAN_B], hp, t, x, v, fh_ext)
    fe_free, m_env, w_env = environment.forces(env, x, v)
    fe_free += fe_ext
    Ff = mechanics.friction(v, P[P_VISCOUS], P[P_COULOMB], P[P_VCOUL])
    Fstop = mechanics.end_stop(x, v, P[P_STROKE], P[P_STOP_K], P[P_STOP_C])
    acc = (Fa + Fh + fe_free - w_env + Ff + Fstop) / (P[P_MP] + m_env)
    Fe = fe_free - m_env * acc - w_env

    # supply rate (§6) and exergy power flow (§8)
    s = ((P[P_RHO] + 1.0) * Fh + Fe) * v
    F0 = P[P_PATM] * P[P_AP]
    pi_flow = storage.flow_exergy_power(mdot_in, mdot_out, T_in, m, T, length - L0, R=R, gamma=gamma,
                                        T0=T0, F0=F0, L0=L0)
    heat_ex = storage.heat_exergy_power(Q, T, T0)

    dy[X] = v
    dy[V] = acc
    dy[M] = dm
    dy[TEMP] = dT
    dy[SPOOL] = (u - y[SPOOL]) / tau if tau > 0.0 else 0.0
    dy[SUPPLIED] = s
    dy[MECH] = -Fa * v
    dy[FLOW] = pi_flow
    dy[HEAT] = heat_ex
    dy[AIR_IN] = mdot_in
    dy[FRICTION] = -Ff * v
    dy[HEAT_IN] = Q

    out[O_P] = p
    out[O_FA] = Fa
    out[O_FH] = Fh
    out[O_FE] = Fe
    out[O_FF] = Ff
    out[O_FSTOP] = Fstop
    out[O_MDOT_IN] = mdot_in
    out[O_MDOT_OUT] = mdot_out
    out[O_T_IN] = T_in
    out[O_Q] = Q
    out[O_S] = s
    out[O_PI_FLOW] = pi_flow
    out[O_HEAT_EX] = heat_ex
    out[O_ACC] = acc
    out[O_A] = a
    out[O_KH] = Kh if math.isfinite(Kh) else -1.0


def initial_state(x: float, v: float, p: float, T: float, spool: float, P: np.ndarray
                  ) -> np.ndarray:
    """State vector at ``x`` m, ``v`` m/s, pressure ``p`` Pa, temperature ``T`` K (P1)."""
    y = np.zeros(N_STATES)
    y[X], y[V], y[TEMP], y[SPOOL] = x, v, T, spool
    y[M] = p * P[P_A1] * (P[P_L0] + x) / (P[P_R] * T)
    return y


def to_nlsys(model: PlantModel, name: str = "amplifier_plant"):
    """The plant as a python-control nonlinear I/O system (``control.nlsys``).

    States ``x, v, m, T`` (and ``a`` with a spool lag); inputs ``u`` (valve command),
    ``Fh`` N and ``Fe`` N (external forces, added to the scenario's human and environment;
    the returned system has the human model switched to ``external``); outputs ``x, v, p,
    T, Fa``. Linearise with ``control.linearize(sys, xeq, ueq)``.
    """
    import control

    P = model.params.copy()
    P[P_HUMAN_MODEL] = human.EXTERNAL
    lag = P[P_TAU] > 0.0
    idx = [X, V, M, TEMP] + ([SPOOL] if lag else [])
    names = [STATE_NAMES[i] for i in idx]
    env = model.environment
    hp = model.human_profile

    def full(xs):
        y = np.zeros(N_STATES)
        y[idx] = xs
        return y

    def update(t, xs, us, params):
        dy = np.empty(N_STATES)
        out = np.empty(N_OUTPUTS)
        evaluate(t, full(xs), us[0], P, hp, env, us[1], us[2], dy, out)
        return dy[idx]

    def output(t, xs, us, params):
        dy = np.empty(N_STATES)
        out = np.empty(N_OUTPUTS)
        y = full(xs)
        evaluate(t, y, us[0], P, hp, env, us[1], us[2], dy, out)
        return np.array([y[X], y[V], out[O_P], y[TEMP], out[O_FA]])

    return control.nlsys(update, output, states=names, inputs=["u", "Fh", "Fe"],
                         outputs=["x", "v", "p", "T", "Fa"], name=name)

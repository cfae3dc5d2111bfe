"""The plant: inertia, chamber and valve coupled into one state-space model.

States (index constants below): ``x`` m, ``v`` m/s, ``m`` kg, ``T`` K, the spool opening
``a`` (-1..1, a state only with a spool lag), then quadratures integrated with the states so
that the books are kept by the integrator, not by differencing samples (docs/physics.md §8):
``supplied`` J (integral of the supply rate ``s``, §6), ``mech`` J (integral of ``-Fa v``),
``flow`` J (integral of ``Pi_flow``), ``heat`` J (integral of ``Q (1 - T0/T)``, <= 0),
``air_in`` kg (integral of ``mdot_in``), ``friction`` J (integral of ``-Ff v``, >= 0) and
``heat_in`` J (integral of ``Q``), ``human_work`` J (integral of ``Fh v``) and ``stop_work``
J (integral of ``Fstop v``), the last two for the energy budget (docs/physics.md §8a). A
double-acting actuator adds the rod side's states and its share of the books, ``mech2``,
``flow2``, ``heat2`` J (§10, §8a).

The physics lives in :mod:`amplifier.physics`; :func:`evaluate` only couples the kernels.
Everything it reads is a flat float array, so a compiled path can reuse it unchanged.

The four arrays (states, parameters, inputs, outputs) are each declared once below, as a
table of rows of :class:`amplifier.layout.Layout` (name, SI unit, meaning); every index constant,
count and name/unit tuple derives from its table, and :func:`make_params` is the one way to
build a parameter array. High-level code reads the arrays by name (``model.named.A1``,
``STATES.view(states).x``); the hot loops keep the index constants, which numba folds in.
The inputs (:data:`INPUTS`: the valve commands ``u``, ``u2`` and the external forces
``Fh``, ``Fe``) are what the loop, the linearisation and the python-control export feed the
right-hand side by name; nothing travels as a parameter row.

Adding the rod-side chamber of a double-acting actuator (docs/physics.md §10) is a matter of
rows: ``m_rod`` kg and ``T_rod`` K (and the books' quadratures of that chamber) in
:data:`STATES`, ``A2`` m^2, ``L0_rod`` m, the rod side's heat coefficient and an actuator-type
code in :data:`PARAMS`, ``p_rod`` Pa and the rod side's flows and heat in :data:`OUTPUTS`, each
one ``NAME = TABLE.add(name, unit, meaning)`` line. Append them at the end of each table: the
single-chamber indices then stay as they are, and a single-acting run integrates only the
first rows of the state vector, as many as the single-chamber table has (keep that count as
a constant of its own): the integrators loop over ``y.shape[0]``, and their error norm is an
RMS over the states, so inert extra rows would change the steps and the numbers.
:func:`make_params` then asks every caller for the new required rows by name (assembly,
warm-up, the tests' ``model_arrays``), the record and the compiled kernels size themselves
from the counts, and the compiled cache is stamped with this file and ``layout.py``.

What the rows do not bring is the physics: :func:`evaluate` calls
:func:`amplifier.physics.chamber.balance` a second time for the rod side (with its own valve
port, :mod:`amplifier.physics.valve`), the actuator force becomes ``p A1 - p_rod A2 - patm Ar``
with the rod area ``Ar = A1 - A2`` and the rod side's volume ``A2 (L0_rod + stroke - x)``
(§10), :func:`initial_state` takes ``p_rod`` and ``T_rod``,
:func:`amplifier.simulation.tolerances` gives the new states their scales by name, and the
run folder's columns (:func:`amplifier.simulation.columns`) gain the rod side's. The test
``tests/test_layout.py`` extends the three tables by such rows and checks that the
indices, counts and names stay consistent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amplifier import environment, human
from amplifier.layout import Layout, Named
from amplifier.physics import chamber, joint_storage, mechanics, storage, valve

# --- layouts -----------------------------------------------------------------------------
# Each flat array is declared once, as a table (amplifier.layout): a row's index is its
# position, and every index constant, count and name/unit tuple below derives from the table.
# The constants are plain module-level ints: numba folds them into the compiled kernels.

STATES = Layout("state")
X = STATES.add("x", "m", "piston position, 0 at the cap end (§5)")
V = STATES.add("v", "m/s", "piston velocity (§5)")
M = STATES.add("m", "kg", "air mass in the chamber (§4)")
TEMP = STATES.add("T", "K", "air temperature in the chamber (§4)")
SPOOL = STATES.add("a", "1", "spool opening -1..1; a state only with a spool lag (§3)")
SUPPLIED = STATES.add("supplied", "J", "integral of the supply rate s (§6)")
MECH = STATES.add("mech", "J", "integral of -Fa v: mechanical work into the chamber (§8)")
FLOW = STATES.add("flow", "J", "integral of Pi_flow: flow exergy into the chamber (§8)")
HEAT = STATES.add("heat", "J", "integral of Q (1 - T0/T): heat exergy, <= 0 (§8)")
AIR_IN = STATES.add("air_in", "kg", "integral of mdot_in: air taken from the supply")
FRICTION = STATES.add("friction", "J", "integral of -Ff v: friction dissipation, >= 0 (§5)")
HEAT_IN = STATES.add("heat_in", "J", "integral of Q: heat into the gas (§4)")
HUMAN_WORK = STATES.add("human_work", "J", "integral of Fh v: the human's work on the machine (§5)")
STOP_WORK = STATES.add("stop_work", "J", "integral of Fstop v: the end stops' work on the machine (§5)")
N_STATES_SINGLE = STATES.count
"""States a single-acting run integrates: the rows above (its numbers do not depend on the
rod-side rows below, which it neither integrates nor weighs in the error norm)."""
# the rod side of a double-acting actuator (docs/physics.md §10); on a double-acting actuator
# the books' quadratures above are the sums over both chambers (mech is -Fa v with the joint Fa)
M2 = STATES.add("m2", "kg", "air mass in the rod-side chamber 2 (§10)")
TEMP2 = STATES.add("T2", "K", "air temperature in the rod-side chamber 2 (§10)")
SPOOL2 = STATES.add("a2", "1", "rod-side spool opening -1..1 of dual_three_way with a spool lag (§10)")
# the rod side's share of the books above (docs/physics.md §8a): mech - mech2 is the cap side's
# and the rod's in the atmosphere, flow - flow2 and heat - heat2 the cap side's
MECH2 = STATES.add("mech2", "J", "integral of p2 A2 v: mechanical work into the rod-side chamber (§10)")
FLOW2 = STATES.add("flow2", "J", "integral of Pi_flow2: flow exergy into the rod-side chamber (§10)")
HEAT2 = STATES.add("heat2", "J", "integral of Q2 (1 - T0/T2): the rod side's heat exergy, <= 0 (§10)")
STATES.freeze()
N_STATES = STATES.count
STATE_NAMES = STATES.names
STATE_UNITS = STATES.units

PARAMS = Layout("parameter")
P_R = PARAMS.add("R", "J/(kg K)", "specific gas constant (§2)")
P_GAMMA = PARAMS.add("gamma", "1", "ratio of specific heats cp/cv (§2)")
P_T0 = PARAMS.add("T0", "K", "ambient temperature (§2)")
P_PATM = PARAMS.add("patm", "Pa", "ambient (exhaust) pressure (§3)")
P_PS = PARAMS.add("ps", "Pa", "supply pressure (§3)")
P_TS = PARAMS.add("Ts", "K", "supply temperature (§3)")
P_A1 = PARAMS.add("A1", "m^2", "cap-side piston area pi bore^2 / 4 (§2)")
P_AP = PARAMS.add("Ap", "m^2", "area the ambient pressure acts on, on the other side (§5)")
P_BORE = PARAMS.add("bore", "m", "cylinder bore (the wall heat-transfer area, §4)")
P_L0 = PARAMS.add("L0", "m", "dead length: chamber volume at x = 0 over A1 (§2)")
P_STROKE = PARAMS.add("stroke", "m", "stroke: the end stops sit at 0 and here (§5)")
P_HEAT_MODEL = PARAMS.add("heat_model", "1",
                          "heat-transfer model code, amplifier.physics.chamber.HEAT_MODELS (§4)")
P_HEAT_K = PARAMS.add("heat_K", "W/K or W/(m^2 K)",
                      "conductance Kh W/K (conductive) or film coefficient h W/(m^2 K) (wall)",
                      0.0)
P_VISCOUS = PARAMS.add("viscous", "N s/m", "viscous friction coefficient (§5)", 0.0)
P_COULOMB = PARAMS.add("coulomb", "N", "Coulomb friction force (§5)", 0.0)
P_VCOUL = PARAMS.add("coulomb_velocity", "m/s", "velocity scale of the Coulomb tanh (§5)",
                     mechanics.V_COULOMB)
P_STOP_K = PARAMS.add("stop_k", "N/m", "end-stop stiffness (§5)", 0.0)
P_STOP_C = PARAMS.add("stop_c", "N s/m", "end-stop damping (§5)", 0.0)
P_VALVE_MODEL = PARAMS.add("valve_model", "1", "valve model code: 0 orifice, 1 ISO 6358 (§3)")
P_VALVE_C1 = PARAMS.add("valve_c1", "1 or m^3/(s Pa)",
                        "orifice discharge coefficient Cf, or ISO 6358 conductance C (§3)")
P_VALVE_C2 = PARAMS.add("valve_c2", "m^2 or 1",
                        "orifice full-open area, or ISO 6358 critical ratio b (§3)")
P_PCR = PARAMS.add("pcr", "1", "critical pressure ratio of the valve (§3)")
P_TAU = PARAMS.add("tau", "s", "spool time constant; 0: no lag, the spool is the command (§3)",
                   0.0)
P_MP = PARAMS.add("Mp", "kg", "moving mass of piston and load (§5)")
P_RHO = PARAMS.add("rho", "1", "supply-rate gain: s = ((rho + 1) Fh + Fe) v (§6)", 0.0)
P_HUMAN_MODEL = PARAMS.add("human_model", "1", "human model code, amplifier.human.MODELS (§5)")
P_HUMAN_K = PARAMS.add("human_K", "N/m", "human arm stiffness (impedance model, §5)", 0.0)
P_HUMAN_B = PARAMS.add("human_B", "N s/m", "human arm damping (impedance model, §5)", 0.0)
P_PSI = PARAMS.add("psi", "1",
                   "choked-flow function of gamma (valve.choked_flow_function); 0: the valve "
                   "computes it at every call (§3)", 0.0)
P_ACTUATOR = PARAMS.add("actuator", "1", "actuator type: 0 single_acting, 1 double_acting (§10)",
                        0.0)
P_A2 = PARAMS.add("A2", "m^2", "rod-side annulus area A1 - Ar (§10; 0 single-acting)", 0.0)
P_L2 = PARAMS.add("L2", "m", "rod-side dead length (§10)", 0.0)
P_ROD = PARAMS.add("rod", "m", "rod diameter (the rod side's wall heat-transfer area, §10)", 0.0)
P_VALVE_CONFIG = PARAMS.add("valve_config", "1",
                            "valve configuration: 0 three_way, 1 five_three, 2 dual_three_way (§10)",
                            0.0)
PARAMS.freeze()
N_PARAMS = PARAMS.count
PARAM_NAMES = PARAMS.names
PARAM_UNITS = PARAMS.units

INPUTS = Layout("input")
I_U = INPUTS.add("u", "1", "valve command -1..1: the 3-way valve of a single chamber, the 5/3 "
                 "spool, or the cap side's 3-way valve of dual_three_way (§3, §10)")
I_U2 = INPUTS.add("u2", "1", "rod-side 3-way valve command -1..1 of dual_three_way (§10); "
                  "ignored by the other valves")
I_FH = INPUTS.add("Fh", "N", "external force added to the human's (the python-control export "
                  "and the linearisation feed it; 0 in a simulation, §5)")
I_FE = INPUTS.add("Fe", "N", "external force added to the environment's (as Fh, §5)")
INPUTS.freeze()
N_INPUTS = INPUTS.count
INPUT_NAMES = INPUTS.names


def inputs(u: float = 0.0, u2: float = 0.0, Fh: float = 0.0, Fe: float = 0.0) -> np.ndarray:
    """The plant's input array (:data:`INPUTS`): valve commands ``u``, ``u2`` (-1..1) and
    the external forces ``Fh``, ``Fe`` N."""
    w = np.empty(N_INPUTS)
    w[I_U], w[I_U2], w[I_FH], w[I_FE] = u, u2, Fh, Fe
    return w


OUTPUTS = Layout("output")
O_P = OUTPUTS.add("p", "Pa", "chamber pressure (§2)")
O_FA = OUTPUTS.add("Fa", "N", "actuator force on the piston (§5)")
O_FH = OUTPUTS.add("Fh", "N", "human force on the machine (§5)")
O_FE = OUTPUTS.add("Fe", "N", "environment force on the machine (§5)")
O_FF = OUTPUTS.add("Ff", "N", "friction force (§5)")
O_FSTOP = OUTPUTS.add("Fstop", "N", "end-stop force (§5)")
O_MDOT_IN = OUTPUTS.add("mdot_in", "kg/s", "mass flow into the chamber (§3)")
O_MDOT_OUT = OUTPUTS.add("mdot_out", "kg/s", "mass flow out of the chamber (§3)")
O_T_IN = OUTPUTS.add("T_in", "K", "temperature of the entering air (§3)")
O_Q = OUTPUTS.add("Q", "W", "heat into the gas (§4)")
O_S = OUTPUTS.add("s", "W", "supply rate ((rho + 1) Fh + Fe) v (§6)")
O_PI_FLOW = OUTPUTS.add("Pi_flow", "W", "flow exergy power into the chamber (§8)")
O_HEAT_EX = OUTPUTS.add("heat_exergy", "W", "heat exergy power Q (1 - T0/T) (§8)")
O_ACC = OUTPUTS.add("acc", "m/s^2", "piston acceleration (§5)")
O_A = OUTPUTS.add("spool", "1", "spool opening -1..1 after the clamp (§3)")
O_KH = OUTPUTS.add("Kh", "W/K", "heat-transfer conductance; -1 for the isothermal model (§4)")
O_P2 = OUTPUTS.add("p2", "Pa", "rod-side chamber pressure (§10; 0 single-acting)")
O_MDOT_IN2 = OUTPUTS.add("mdot_in2", "kg/s", "mass flow into the rod-side chamber (§10)")
O_MDOT_OUT2 = OUTPUTS.add("mdot_out2", "kg/s", "mass flow out of the rod-side chamber (§10)")
O_T_IN2 = OUTPUTS.add("T_in2", "K", "temperature of the air entering the rod side (§10)")
O_Q2 = OUTPUTS.add("Q2", "W", "heat into the rod-side gas (§10)")
O_PI_FLOW2 = OUTPUTS.add("Pi_flow2", "W", "flow exergy power into the rod side (§10)")
O_HEAT_EX2 = OUTPUTS.add("heat_exergy2", "W", "heat exergy power Q2 (1 - T0/T2) (§10)")
O_A2 = OUTPUTS.add("spool2", "1", "rod-side valve opening -1..1 after the clamp (§10)")
O_KH2 = OUTPUTS.add("Kh2", "W/K", "rod-side heat conductance; -1 isothermal (§10)")
O_U2 = OUTPUTS.add("u2", "1", "rod-side valve command held now (dual_three_way, §10)")
OUTPUTS.freeze()
N_OUTPUTS = OUTPUTS.count
OUTPUT_NAMES = OUTPUTS.names
OUTPUT_UNITS = OUTPUTS.units


def make_params(**named: float) -> np.ndarray:
    """The plant's parameter array from one keyword per :data:`PARAMS` row (SI units).

    The one way to build a parameter array (assembly, warm-up, benchmarks and tests use
    it). Rows with a default (friction, end stop, spool lag, ``rho``, the human's stiffness
    and damping, ``psi``, the heat coefficient) may be left out; leaving out a required row
    or passing an unknown name raises ``TypeError`` naming them.

    >>> import math
    >>> P = make_params(R=287.05, gamma=1.4, T0=293.15, patm=1e5, ps=6e5, Ts=293.15,
    ...                 A1=1e-3, Ap=1e-3, bore=math.sqrt(4e-3 / math.pi), L0=0.01,
    ...                 stroke=0.2, heat_model=0, valve_model=0, valve_c1=0.8,
    ...                 valve_c2=1e-6, pcr=0.5, Mp=1.0, human_model=1)
    >>> P.shape == (N_PARAMS,), float(P[P_PS])
    (True, 600000.0)
    """
    return PARAMS.make(**named)


make_params.__signature__ = PARAMS.signature()  # help(make_params) lists every row


@dataclass(frozen=True)
class PlantModel:
    """Everything the right-hand side reads: flat arrays, no Python objects inside.

    Attributes
    ----------
    params : ndarray, shape (N_PARAMS,)
        Scalar parameters, SI units, indexed by the ``P_*`` constants (the :data:`PARAMS`
        table; build it with :func:`make_params`).
    human_profile : ndarray
        Encoded motion (m) or force (N) profile of the human (:mod:`amplifier.profiles`).
    environment : ndarray, shape (n, 4)
        Environment rows (:mod:`amplifier.environment`).
    """

    params: np.ndarray
    human_profile: np.ndarray
    environment: np.ndarray = field(default_factory=lambda: np.zeros((1, 4)))

    def p(self, key: int | str) -> float:
        """One scalar parameter, SI units, by its :data:`PARAMS` row name or ``P_*`` index."""
        return float(self.params[PARAMS.index(key) if isinstance(key, str) else key])

    @property
    def named(self) -> Named:
        """The parameters by row name (``model.named.A1`` m^2; :meth:`Layout.view`)."""
        return PARAMS.view(self.params)


def evaluate(t: float, y: np.ndarray, w: np.ndarray, P: np.ndarray, hp: np.ndarray,
             env: np.ndarray, dy: np.ndarray, out: np.ndarray) -> None:
    """Right-hand side and outputs of the plant at time ``t`` s, state ``y``, inputs ``w``.

    Fills ``dy`` (state derivatives) and ``out`` (the ``O_*`` outputs). ``w`` holds the
    inputs by name (:data:`INPUTS`, built by :func:`inputs`): the valve commands ``u`` and
    ``u2`` and the forces ``Fh``, ``Fe`` N added to the human's and environment's (the
    python-control export feeds them; a simulation holds them at 0). Stays finite at unphysical trial states (``m, T <= 0``,
    ``L0 + x <= 0``) so a solver rejects the step instead of raising (docs/physics.md §9).

    A single-acting actuator (``P[P_ACTUATOR] == 0``) reads and writes only the first
    :data:`N_STATES_SINGLE` rows of ``y`` and ``dy``. A double-acting one (docs/physics.md
    §10) adds the rod-side chamber: its own valve port (``five_three``: the opening ``-a`` of
    the one spool; ``dual_three_way``: the input ``u2``), §4 balance and heat, the
    force ``p A1 - p2 A2 - patm Ar`` (``Ap`` holds ``Ar``), and the books summed over both
    chambers with each chamber's ``e_m`` taken at the joint dead state ``xbar``.
    """
    u, u2, fh_ext, fe_ext = w[I_U], w[I_U2], w[I_FH], w[I_FE]
    R, gamma, T0 = P[P_R], P[P_GAMMA], P[P_T0]
    A1, L0 = P[P_A1], P[P_L0]
    x, v = y[X], y[V]
    m = max(y[M], 1e-300)
    T = max(y[TEMP], 1e-6)
    length = max(L0 + x, 1e-9)
    p = m * R * T / (A1 * length)  # §2, P1
    double = P[P_ACTUATOR] != 0.0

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

    # the rod side (§10): chamber 2 of volume A2 (L2 + stroke - x), dV2/dt = -A2 v
    p2 = 0.0
    a2 = 0.0
    mdot_in2, mdot_out2, T_in2, Q2, Kh2, dm2, dT2 = 0.0, 0.0, T0, 0.0, 0.0, 0.0, 0.0
    m2, T2, length2 = 1.0, T0, 1.0
    if double:
        A2, L2, stroke = P[P_A2], P[P_L2], P[P_STROKE]
        m2 = max(y[M2], 1e-300)
        T2 = max(y[TEMP2], 1e-6)
        length2 = max(L2 + stroke - x, 1e-9)
        p2 = m2 * R * T2 / (A2 * length2)
        if P[P_VALVE_CONFIG] == 2.0:  # dual_three_way: a command of its own
            a2 = y[SPOOL2] if tau > 0.0 else u2
            a2 = min(max(a2, -1.0), 1.0)
        else:  # five_three: one spool, the rod side opens the other way
            a2 = -a
        mdot_in2, mdot_out2, T_in2 = valve.three_way(
            a2, p2, T2, P[P_PS], P[P_TS], P[P_PATM], T0, int(P[P_VALVE_MODEL]), P[P_VALVE_C1],
            P[P_VALVE_C2], gamma, R, P[P_PCR], P[P_PSI])
        Kh2 = chamber.conductance_rod(model, P[P_HEAT_K], length2, A2, P[P_BORE], P[P_ROD])
        dm2, dT2, Q2 = chamber.balance(m2, T2, stroke - x, -v, mdot_in2, mdot_out2, T_in2, Kh2,
                                       model == chamber.ISOTHERMAL, T0, A2, L2, R, gamma)

    # mechanics (§5; §10: minus the rod side's p2 A2, Ap = Ar)
    Fa = mechanics.actuator_force(p, A1, P[P_PATM], P[P_AP])
    if double:
        Fa -= p2 * P[P_A2]
    Fh = human.force(int(P[P_HUMAN_MODEL]), P[P_HUMAN_K], P[P_HUMAN_B], hp, t, x, v, fh_ext)
    fe_free, m_env, w_env = environment.forces(env, x, v)
    fe_free += fe_ext
    Ff = mechanics.friction(v, P[P_VISCOUS], P[P_COULOMB], P[P_VCOUL])
    Fstop = mechanics.end_stop(x, v, P[P_STROKE], P[P_STOP_K], P[P_STOP_C])
    acc = (Fa + Fh + fe_free - w_env + Ff + Fstop) / (P[P_MP] + m_env)
    Fe = fe_free - m_env * acc - w_env

    # supply rate (§6) and exergy power flow (§8; §10 per chamber at the joint dead state)
    s = ((P[P_RHO] + 1.0) * Fh + Fe) * v
    pi_flow2 = 0.0
    heat_ex2 = 0.0
    if double:
        total = L0 + P[P_L2] + P[P_STROKE]
        lbar1 = joint_storage.balance_length(m * R * T0, m2 * R * T0, P[P_PATM] * P[P_AP],
                                             total)
        lbar1 = min(max(lbar1, 1e-12 * total), total * (1.0 - 1e-12))  # finite at trial states
        lbar2 = total - lbar1
        # e_m of each chamber needs only its dead length: F0 = m R T0 / (its length at xbar)
        pi_flow = storage.flow_exergy_power(mdot_in, mdot_out, T_in, m, T, length - L0, R=R,
                                            gamma=gamma, T0=T0, F0=m * R * T0 / lbar1, L0=L0)
        pi_flow2 = storage.flow_exergy_power(mdot_in2, mdot_out2, T_in2, m2, T2, length2, R=R,
                                             gamma=gamma, T0=T0, F0=m2 * R * T0 / lbar2, L0=0.0)
        heat_ex2 = storage.heat_exergy_power(Q2, T2, T0)
    else:
        F0 = P[P_PATM] * P[P_AP]
        pi_flow = storage.flow_exergy_power(mdot_in, mdot_out, T_in, m, T, length - L0, R=R,
                                            gamma=gamma, T0=T0, F0=F0, L0=L0)
    heat_ex = storage.heat_exergy_power(Q, T, T0)

    dy[X] = v
    dy[V] = acc
    dy[M] = dm
    dy[TEMP] = dT
    dy[SPOOL] = (u - y[SPOOL]) / tau if tau > 0.0 else 0.0
    dy[SUPPLIED] = s
    dy[MECH] = -Fa * v
    dy[FLOW] = pi_flow + pi_flow2
    dy[HEAT] = heat_ex + heat_ex2
    dy[AIR_IN] = mdot_in + mdot_in2
    dy[FRICTION] = -Ff * v
    dy[HEAT_IN] = Q + Q2
    dy[HUMAN_WORK] = Fh * v
    dy[STOP_WORK] = Fstop * v
    if double:
        dy[M2] = dm2
        dy[TEMP2] = dT2
        dy[SPOOL2] = (u2 - y[SPOOL2]) / tau if (tau > 0.0 and P[P_VALVE_CONFIG] == 2.0) else 0.0
        dy[MECH2] = p2 * P[P_A2] * v
        dy[FLOW2] = pi_flow2
        dy[HEAT2] = heat_ex2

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
    out[O_P2] = p2
    out[O_MDOT_IN2] = mdot_in2
    out[O_MDOT_OUT2] = mdot_out2
    out[O_T_IN2] = T_in2
    out[O_Q2] = Q2
    out[O_PI_FLOW2] = pi_flow2
    out[O_HEAT_EX2] = heat_ex2
    out[O_A2] = a2
    out[O_KH2] = Kh2 if math.isfinite(Kh2) else -1.0
    out[O_U2] = u2


def initial_state(x: float, v: float, p: float, T: float, spool: float, P: np.ndarray,
                  p2: float = math.nan, T2: float = math.nan) -> np.ndarray:
    """State vector at ``x`` m, ``v`` m/s, pressure ``p`` Pa, temperature ``T`` K (P1).

    A single-acting ``P`` gives the :data:`N_STATES_SINGLE` rows a single-acting run
    integrates; a double-acting one all :data:`N_STATES`, the rod side at ``p2`` Pa and
    ``T2`` K (docs/physics.md §10; nan: ambient pressure and temperature).
    """
    double = P[P_ACTUATOR] != 0.0
    y = np.zeros(N_STATES if double else N_STATES_SINGLE)
    y[X], y[V], y[TEMP], y[SPOOL] = x, v, T, spool
    y[M] = p * P[P_A1] * (P[P_L0] + x) / (P[P_R] * T)
    if double:
        p2 = P[P_PATM] if math.isnan(p2) else p2
        T2 = P[P_T0] if math.isnan(T2) else T2
        y[TEMP2] = T2
        y[M2] = p2 * P[P_A2] * (P[P_L2] + P[P_STROKE] - x) / (P[P_R] * T2)
    return y


def to_nlsys(model: PlantModel, name: str = "amplifier_plant"):
    """The plant as a python-control nonlinear I/O system (``control.nlsys``).

    States ``x, v, m, T`` (and ``a`` with a spool lag; a double-acting actuator adds
    ``m2, T2``, and ``a2`` for dual_three_way with a lag, and the output ``p2``, §10);
    inputs by name, the rows of :data:`INPUTS`: ``u`` (valve command), ``u2`` (the rod-side
    valve's, dual_three_way only; elsewhere the rod side follows ``u``), ``Fh`` N and ``Fe``
    N (external forces, added to the scenario's human and environment; the returned system
    has the human model switched to ``external``); outputs ``x, v, p, T, Fa``. Linearise
    with ``control.linearize(sys, xeq, ueq)``.
    """
    import control

    P = model.params.copy()
    PARAMS.view(P).human_model = human.EXTERNAL
    lag = model.p("tau") > 0.0
    dual = model.p("actuator") != 0.0 and model.p("valve_config") == 2.0
    idx = [X, V, M, TEMP] + ([SPOOL] if lag else [])
    if model.p("actuator") != 0.0:  # the rod side (docs/physics.md §10)
        idx += [M2, TEMP2] + ([SPOOL2] if lag and dual else [])
    names = [STATE_NAMES[i] for i in idx]
    env = model.environment
    hp = model.human_profile
    fed = [I_U] + ([I_U2] if dual else []) + [I_FH, I_FE]  # the inputs the system takes

    def full(xs):
        y = np.zeros(N_STATES)
        y[idx] = xs
        return y

    def given(us):
        w = np.zeros(N_INPUTS)
        w[fed] = us[:len(fed)]
        return w

    def update(t, xs, us, params):
        dy = np.empty(N_STATES)
        out = np.empty(N_OUTPUTS)
        evaluate(t, full(xs), given(us), P, hp, env, dy, out)
        return dy[idx]

    double = model.p("actuator") != 0.0

    def output(t, xs, us, params):
        dy = np.empty(N_STATES)
        out = np.empty(N_OUTPUTS)
        y = full(xs)
        evaluate(t, y, given(us), P, hp, env, dy, out)
        if double:
            return np.array([y[X], y[V], out[O_P], y[TEMP], out[O_FA], out[O_P2]])
        return np.array([y[X], y[V], out[O_P], y[TEMP], out[O_FA]])

    return control.nlsys(update, output, states=names, inputs=[INPUT_NAMES[i] for i in fed],
                         outputs=["x", "v", "p", "T", "Fa"] + (["p2"] if double else []),
                         name=name)

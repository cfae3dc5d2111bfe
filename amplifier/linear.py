"""Linear passivity analysis of the closed loop with python-control (docs/physics.md §5, §6).

What is built
-------------
The closed loop of a scenario, as a python-control interconnection of

- the plant, :func:`amplifier.plant.to_nlsys` (inputs ``u``, ``Fh`` N, ``Fe`` N; the
  scenario's environment stays inside, ``Fe`` is an extra force on it);
- a force sensor, a static map ``(x, v, p, T, Fh, Fe_ext) -> Fe`` that evaluates the plant
  kernel :func:`amplifier.plant.evaluate` (the environment force the controller
  measures: a carried mass contributes ``-M (dv/dt + g)``, which depends on the state and
  ``Fh``, not on ``u``);
- the controller in continuous form (:data:`CONTINUOUS_LAWS`). For ``force_scaling`` it is
  the controller's own methods (``desired_force``, ``pressure_reference``,
  ``flow_for_pressure_rate``, ``valve_command``): the flow inversion is a static map from
  ``(x, v, p, T, Fh, Fe)`` to ``u``; its backward-difference feed-forward ``dP*/dt`` is a
  first-order filtered derivative ``s/(1 + s Ts/2)`` (the backward difference is a
  derivative delayed by half a sample), and the sample-and-hold is a lag ``1/(1 + s Ts/2)``
  on the commanded flow, with ``Ts`` the control period (``1e-4`` s when the scenario's control is
  continuous). ``closed`` is ``u = 0``. Caveat: with a spool lag (``valve.time_constant >
  0``) the valve's kink at ``u = 0`` (filling and venting slopes differ) sits behind the
  lag, and the central differences average the two slopes; the linear model is then only
  indicative.

It is linearised by central differences with per-state steps (python-control's
``linearize`` uses one absolute step for all states, too coarse for a chamber mass of
1e-4 kg) about an operating point (:func:`operating_point`): the equilibrium at position
``x_op`` with ``v = 0``, ``T = T0``, the valve shut, and the human force that holds it. For
``force_scaling`` that force is ``Fh = -Fe/(rho+1)`` (the carried weight, springs and walls
at ``x_op``), so that ``Fa = Fa* = -Fh - Fe``.

What is reported
----------------
- The admittance the human feels ``Y_h(s) = v/Fh`` and the scaled-port admittance
  ``Y(s) = v / ((rho+1) Fh)`` (the supply rate of docs/physics.md §6 with ``Fe`` held by the
  environment model): frequency response over 0.01-100 Hz, poles.
- Positive realness of the scaled port: ``min_w Re Y(jw) >= 0`` on the grid (a necessary
  condition for the port ``((rho+1) Fh, v)`` of the linearised loop to be passive).
- ``control.ispassive`` and the passivity indices ``control.get_input_ff_index`` and
  ``control.get_output_fb_index`` (python-control 0.10 has no ``get_relative_index``).
  They solve LMIs with cvxopt; when cvxopt is not installed the report says so and they
  are skipped.
- The ideal admittance of the amplification law, ``(rho+1) s / ((ML + Me) s^2 + (be +
  (ML/Mp) c) s + ke)`` (``Me``, ``be``, ``ke``: carried mass, damping and stiffness of the
  environment; ``c``: the piston's friction slope, which the controller does not
  compensate and so is felt ``ML/Mp`` times), and how far the linearised loop is from it.
- :func:`check_nonlinear`: small-amplitude sine force responses of the nonlinear sampled
  closed loop (:func:`amplifier.simulation.simulate` with ``human: {model: force}``) about
  the operating point, fitted at the forcing frequency and compared with the linear
  prediction in gain and phase. The amplitude stays small-signal at the operating point
  (:func:`small_signal_limits`: inside a wall contact, clear of the end stops, below valve
  saturation and between ``Patm`` and ``Ps``); a check that still disagrees beyond
  :func:`check_tolerances` marks the result not trusted (``trusted``, ``trust_reason`` in
  ``linear.json``, a warning atop ``linear.md``, the command's last line; the exit code
  stays 0).

Measured on ``scenarios/paper-sinusoid.yaml`` (rho = 4, Mv = 1 kg, 10 kg load, 1 kHz
control), about ``x = 0.0902 m`` with ``Fh = 19.62 N``:

- Poles -3019, -801, -181, -2.01 (thermal), -0.577 (friction felt ``ML/Mp`` times, as in
  the ideal law) and one neutral pole (position at constant force).
- ``Y_h`` within 1.8 % in magnitude and 0.5 deg in phase of the ideal law over 0.1-10 Hz:
  the human feels ``(ML + Me)/(rho+1) = 2.6 kg``.
- Sine checks at 0.2, 1 and 5 Hz (2 mm position amplitude, at 5 Hz 1.43 N, a tenth of the
  way to valve saturation): gain errors below 1e-4 and phase errors below 0.03 deg.
- ``Re Y(jw) >= 0`` holds up to 10.4 Hz; above, the sampling (hold plus
  backward-difference feed-forward) makes it slightly negative, min -8.0e-5 m/(N s) at
  60 Hz (6e-4 of ``max |Y|``). With a 1e-6 s period the same law is positive real on the
  whole grid (min +1.8e-7 at 100 Hz), not beyond it: ``Re Y`` crosses zero near 180 Hz and
  stays near -8.3e-8 m/(N s) from 1 to 10 kHz.
- With cvxopt installed (not a dependency): ``ispassive`` False, input feed-forward index
  -8.0e-5 (equal to ``min Re Y`` above, as it must be for a stable SISO port), output
  feedback index about -1.7e5 (meaningless here: ``Y`` is strictly proper). The closed
  valve (a gas spring) gives ``ispassive`` True and an output feedback index of 4.9 N s/m,
  the piston's 5 N s/m viscous friction.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from amplifier import plant
from amplifier.controllers.base import Measurement

# The project modules are imported inside the functions, so that the command line can
# build its parser (add_parser) without loading the simulator.

FREQ_RANGE_HZ = (0.01, 100.0)
"""Frequency grid of the reports, Hz."""
CONTINUOUS_PERIOD = 1.0e-4
"""Control period s assumed when the scenario's control is continuous (``control_rate: null``)."""


class LinearisationError(ValueError):
    """The scenario cannot be linearised (no continuous law, no equilibrium, ...)."""


# --------------------------------------------------------------------------- the loop


@dataclass
class ControllerBlock:
    """A controller in continuous form: a python-control ``nlsys`` and its rest state.

    Attributes
    ----------
    sys : control.NonlinearIOSystem
        Inputs ``x, v, p, T, Fh, Fe``; output ``u``.
    x0 : callable
        ``x0(meas) -> ndarray``: the controller's states at rest at measurement ``meas``.
    scales : ndarray
        Natural scale of each state, for the finite-difference steps.
    rho, virtual_mass : float
        The controller's supply-rate gain and ``Mv`` kg.
    """

    sys: object
    x0: Callable
    scales: np.ndarray
    rho: float
    virtual_mass: float


def _meas(t, u) -> Measurement:
    """The controller's measurement from the block input ``(x, v, p, T, Fh, Fe)`` at ``t`` s
    (and ``p2`` Pa last on a double-acting actuator, docs/physics.md §10)."""
    return Measurement(t=t, x=u[0], v=u[1], p=u[2], T=u[3], Fh=u[4], Fe=u[5],
                       p2=u[6] if len(u) > 6 else math.nan)


def _inputs(ctrl) -> list[str]:
    """The controller block's inputs: the measurement, with ``p2`` on a double-acting
    actuator."""
    return ["x", "v", "p", "T", "Fh", "Fe"] + (["p2"] if ctrl.plant.double else [])


def _force_scaling_double_block(ctrl, period: float) -> ControllerBlock:
    """``force_scaling`` on a double-acting actuator in continuous form (docs/physics.md §10).

    The sampled law tracks ``Fa*`` as a force (``dFa/dt = dFa*/dt - lambda (Fa - Fa*)``)
    through both chambers' flows (:func:`amplifier.controllers.force_scaling.five_three_command`).
    States: ``Fa_ref_filtered`` N (the filtered derivative of ``Fa*``, as ``p_ref_filtered``
    of the single chamber) and ``rate_held`` N/s, the desired force rate after the hold
    lag; the output is the command that gives ``rate_held`` at the current state, so the
    valve and its inverse compose to the identity, as in the single-chamber block.
    """
    import control

    from amplifier.controllers.force_scaling import five_three_command

    tau = 0.5 * period
    ff = bool(ctrl.config.feedforward)
    lam = float(ctrl.config.pressure_gain)
    pl = ctrl.plant
    lo, hi = ctrl.force_range()

    def ref_of(meas):
        return min(max(ctrl.desired_force(meas), lo), hi)

    def update(t, xs, u, params):
        meas = _meas(t, u)
        ref = ref_of(meas)
        dref = (ref - xs[0]) / tau if ff else 0.0
        rate = dref - lam * (ctrl.actuator_force(meas) - ref)
        return np.array([(ref - xs[0]) / tau, (rate - xs[1]) / tau])

    def output(t, xs, u, params):
        meas = _meas(t, u)
        if not (meas.T > 0.0 and meas.p > 0.0 and meas.p2 > 0.0):  # the first static pass
            return np.array([0.0])
        return np.array([five_three_command(ctrl.law_numbers, xs[1], meas.x, meas.v, meas.p,
                                            ctrl.temperature(meas), meas.p2, pl.T0)])

    sys = control.nlsys(update, output, states=["Fa_ref_filtered", "rate_held"],
                        inputs=_inputs(ctrl), outputs=["u"], name="controller")

    def x0(meas):
        return np.array([ref_of(meas), 0.0])

    scale = pl.ps * pl.A1
    return ControllerBlock(sys, x0, np.array([scale, scale / max(period, 1e-3)]), ctrl.rho,
                           ctrl.virtual_mass)


def _force_scaling_block(ctrl, period: float) -> ControllerBlock:
    """``force_scaling`` in continuous form (see module docstring).

    States: ``p_ref_filtered`` Pa (for the filtered derivative of ``P*``) and
    ``mdot_held`` kg/s, the desired net inflow after the hold lag. The output is the
    valve opening that passes ``mdot_held`` at the *current* ``p, T``
    (``ctrl.valve_command``), so the valve and its inverse compose to the identity as in
    the sampled loop (where they meet at the same sample). Holding the opening instead
    would put the valve's kink at ``u = 0`` (filling and venting slopes differ by a factor
    of about 3) between two smooth maps, and central differences across it would give a
    flow-inversion loop gain that is not 1: a spurious unstable pole.
    """
    from amplifier.physics import valve
    import control

    if ctrl.plant.double:
        return _force_scaling_double_block(ctrl, period)
    tau = 0.5 * period
    ff = bool(ctrl.config.feedforward)
    lam = float(ctrl.config.pressure_gain)

    def p_ref(meas):
        return ctrl.pressure_reference(ctrl.desired_force(meas))

    def update(t, xs, u, params):
        meas = _meas(t, u)
        pr = p_ref(meas)
        dpr = (pr - xs[0]) / tau if ff else 0.0
        mdot = ctrl.flow_for_pressure_rate(meas, dpr - lam * (meas.p - pr))
        return np.array([(pr - xs[0]) / tau, (mdot - xs[1]) / tau])

    def output(t, xs, u, params):
        meas = _meas(t, u)
        if not (meas.T > 0.0 and meas.p > 0.0):  # python-control's first static pass
            return np.array([0.0])
        return np.array([ctrl.valve_command(meas, xs[1])])

    sys = control.nlsys(update, output, states=["p_ref_filtered", "mdot_held"],
                        inputs=["x", "v", "p", "T", "Fh", "Fe"], outputs=["u"],
                        name="controller")

    def x0(meas):
        return np.array([p_ref(meas), 0.0])

    pl = ctrl.plant
    full = valve.port_flow(pl.ps, pl.Ts, pl.patm, pl.T0, 1.0, pl.valve_model, pl.valve_c1,
                           pl.valve_c2, pl.gamma, pl.R, pl.pcr)
    return ControllerBlock(sys, x0, np.array([pl.ps, max(full, 1e-9)]), ctrl.rho,
                           ctrl.virtual_mass)


def _closed_block(ctrl, period: float) -> ControllerBlock:
    """``closed``: the valve stays shut, ``u = 0`` (a gas spring)."""
    import control

    sys = control.nlsys(None, lambda t, xs, u, params: np.array([0.0]),
                        inputs=_inputs(ctrl), outputs=["u"], name="controller")
    return ControllerBlock(sys, lambda meas: np.zeros(0), np.zeros(0), 0.0, 0.0)


CONTINUOUS_LAWS: dict[str, Callable] = {"force_scaling": _force_scaling_block,
                                        "closed": _closed_block}
"""Controller type -> ``builder(controller, period) -> ControllerBlock``. A controller
without an entry cannot be linearised; add its continuous law here."""


def _fe_sensor(model: plant.PlantModel):
    """Static nlsys ``(x, v, p, T, Fh, Fe_ext) -> Fe``: the environment force on the machine."""
    from amplifier import human, plant
    import control

    P = model.params.copy()
    par = plant.PARAMS.view(P)
    par.human_model = human.EXTERNAL
    hp, env = model.human_profile, model.environment
    A1, L0, R = par.A1, par.L0, par.R  # m^2, m, J/(kg K)
    double = par.actuator != 0.0  # the rod side's pressure is an input too (§10)

    def output(t, xs, u, params):
        x, v, p, T, Fh, Fe_ext = u[:6]
        # python-control resolves the static signals by iteration, starting from zeros:
        # stay finite there (T = 0) so the iteration can go on
        y = np.zeros(plant.N_STATES)
        y[plant.X], y[plant.V], y[plant.TEMP] = x, v, T
        y[plant.M] = p * A1 * max(L0 + x, 1e-9) / (R * max(T, 1e-6))
        if double:  # p2 at T0: the force, and so Fe, depends on p2 alone
            y[plant.TEMP2] = par.T0
            y[plant.M2] = u[6] * par.A2 * max(par.L2 + par.stroke - x, 1e-9) / (R * par.T0)
        dy = np.empty(plant.N_STATES)
        out = np.empty(plant.N_OUTPUTS)
        plant.evaluate(t, y, plant.inputs(Fh=Fh, Fe=Fe_ext), P, hp, env, dy, out)
        return np.array([out[plant.O_FE]])

    return control.nlsys(None, output, inputs=["x", "v", "p", "T", "Fh", "Fe_ext"]
                         + (["p2"] if double else []), outputs=["Fe"], name="fe_sensor")


@dataclass
class ClosedLoop:
    """The closed loop as a python-control interconnection and what is needed to use it.

    Attributes
    ----------
    sys : control.InterconnectedSystem
        Inputs ``Fh`` N and ``Fe_ext`` N; outputs ``v`` m/s, ``x`` m, ``p`` Pa, ``T`` K,
        ``Fa`` N, ``Fe`` N, ``u``.
    model : PlantModel
    controller : ControllerBlock
    period : float
        Control period s used for the continuous approximations.
    n_plant : int
        Number of plant states (``x, v, m, T`` and ``a`` with a spool lag).
    """

    sys: object
    model: plant.PlantModel
    controller: ControllerBlock
    period: float
    n_plant: int


def closed_loop(s, period: float | None = None) -> ClosedLoop:
    """Build the closed loop of scenario ``s`` (see module docstring).

    ``period`` s overrides the control period of the continuous approximations (default:
    the scenario's ``1/control_rate``, or :data:`CONTINUOUS_PERIOD` when continuous).

    Raises
    ------
    LinearisationError
        If the scenario's controller has no continuous form in :data:`CONTINUOUS_LAWS`.
    """
    from amplifier import assemble, plant
    from amplifier.controllers import registry
    import control

    kind = s.controller.type
    if kind not in CONTINUOUS_LAWS:
        raise LinearisationError(
            f"controller {kind!r} has no continuous form for linearisation "
            f"(available: {', '.join(CONTINUOUS_LAWS)})")
    sim = s.simulation
    if period is None:
        period = CONTINUOUS_PERIOD if sim.control_rate is None else 1.0 / sim.control_rate
    probe = assemble.plant_model(s)
    ctrl = registry.build(s.controller, assemble.plant_info(probe, period), s.base_dir)
    ctrl.reset()
    model = assemble.plant_model(s, rho=ctrl.rho)
    block = CONTINUOUS_LAWS[kind](ctrl, period)
    pl = plant.to_nlsys(model, name="plant")
    sensor = _fe_sensor(model)
    sys = control.interconnect(
        [pl, sensor, block.sys],
        connections=[
            ["plant.u", "controller.u"],
            ["fe_sensor.x", "plant.x"], ["fe_sensor.v", "plant.v"],
            ["fe_sensor.p", "plant.p"], ["fe_sensor.T", "plant.T"],
            ["controller.x", "plant.x"], ["controller.v", "plant.v"],
            ["controller.p", "plant.p"], ["controller.T", "plant.T"],
            ["controller.Fe", "fe_sensor.Fe"],
        ] + ([["controller.p2", "plant.p2"], ["fe_sensor.p2", "plant.p2"]]
             if ctrl.plant.double else []),
        inplist=[["plant.Fh", "fe_sensor.Fh", "controller.Fh"], ["fe_sensor.Fe_ext", "plant.Fe"]],
        inputs=["Fh", "Fe_ext"],
        outlist=["plant.v", "plant.x", "plant.p", "plant.T", "plant.Fa", "fe_sensor.Fe",
                 "controller.u"],
        outputs=["v", "x", "p", "T", "Fa", "Fe", "u"], name="closed_loop")
    return ClosedLoop(sys, model, block, period, pl.nstates)


# ------------------------------------------------------------------ operating point


@dataclass
class OperatingPoint:
    """An equilibrium of the closed loop (SI units).

    Attributes
    ----------
    x, v, p, T, m : float
        Position m, velocity m/s (0), pressure Pa, temperature K, chamber mass kg.
    Fh, Fe, Fa : float
        Human force that holds the equilibrium, environment force and actuator force, N.
    state : ndarray
        The closed-loop state vector.
    inputs : ndarray
        ``[Fh, Fe_ext = 0]``.
    residual : float
        Largest ``|dx_i/dt| / scale_i`` at the point (1/s): how close to rest it is.
    """

    x: float
    v: float
    p: float
    T: float
    m: float
    Fh: float
    Fe: float
    Fa: float
    state: np.ndarray
    inputs: np.ndarray
    residual: float
    p2: float | None = None
    """Rod-side pressure Pa of a double-acting actuator (None on a single chamber)."""
    m2: float | None = None
    """Rod-side mass kg of a double-acting actuator (None on a single chamber)."""

    def to_json(self) -> dict:
        out = {"x": self.x, "v": self.v, "p": self.p, "T": self.T, "m": self.m,
               "Fh": self.Fh, "Fe": self.Fe, "Fa": self.Fa, "residual": self.residual}
        if self.p2 is not None:
            out.update(p2=self.p2, m2=self.m2)
        return out


def _state_scales(loop: ClosedLoop, m_ref: float) -> np.ndarray:

    par = loop.model.named
    sc = [par.stroke, 1.0, m_ref, par.T0]
    if par.tau > 0.0:
        sc.append(1.0)
    if par.actuator != 0.0:  # the rod side (docs/physics.md §10)
        sc += [m_ref * par.A2 / par.A1, par.T0] + ([1.0] if par.tau > 0.0 and
                                                    par.valve_config == 2.0 else [])
    return np.concatenate([np.array(sc), loop.controller.scales])


def operating_point(s, loop: ClosedLoop | None = None, x_op: float | None = None) -> OperatingPoint:
    """The equilibrium at ``x_op`` m (default: the scenario's initial position).

    ``v = 0``, ``T = T0``, valve shut. ``force_scaling``: ``Fh = -Fe/(rho+1)`` and
    ``p = (Fa + Patm Ap)/A1`` with ``Fa = -Fh - Fe``; ``closed``: the scenario's initial
    chamber mass, ``Fh = -Fa - Fe``.

    Raises
    ------
    LinearisationError
        If ``x_op`` lies outside the stroke or the pressure needed outside ``(Patm, Ps)``.
    """
    from amplifier import environment, equilibrium, plant
    from amplifier.physics import mechanics

    s = equilibrium.resolve(s)  # actuator.initial.p: equilibrium, as the run starts
    loop = closed_loop(s) if loop is None else loop
    par = loop.model.named
    A1, Ap, patm, ps = par.A1, par.Ap, par.patm, par.ps
    T0, R, L0 = par.T0, par.R, par.L0
    x = float(s.actuator.initial.x if x_op is None else x_op)
    if not 0.0 <= x <= par.stroke:
        raise LinearisationError(f"operating position x = {x:g} m is outside the stroke "
                                 f"[0, {par.stroke:g}] m")
    fe_free, m_env, w_env = environment.forces(loop.model.environment, x, 0.0)
    stop = mechanics.end_stop(x, 0.0, par.stroke, par.stop_k, par.stop_c)
    Fe = fe_free - w_env  # at rest: no inertial part
    if par.actuator != 0.0:
        return _operating_point_double(s, loop, x, Fe, stop)
    if s.controller.type == "closed":
        ini = s.actuator.initial
        Ti = s.initial_temperature if hasattr(s, "initial_temperature") else (ini.T or T0)
        m = ini.p * A1 * (L0 + ini.x) / (R * Ti)
        p = m * R * T0 / (A1 * (L0 + x))
        Fa = p * A1 - patm * Ap
        Fh = -Fa - Fe - stop
    else:
        rho = loop.controller.rho
        Fh = -(Fe + stop) / (rho + 1.0)
        Fa = -Fh - Fe - stop
        p = (Fa + patm * Ap) / A1
        if not patm < p < ps:
            raise LinearisationError(
                f"equilibrium at x = {x:g} m needs p = {p:.6g} Pa, outside (Patm, Ps) = "
                f"({patm:g}, {ps:g}) Pa: a single chamber cannot hold it")
        m = p * A1 * (L0 + x) / (R * T0)
    meas = Measurement(t=0.0, x=x, v=0.0, p=p, T=T0, Fh=Fh, Fe=Fe)
    xs = [x, 0.0, m, T0] + ([0.0] if loop.n_plant > 4 else [])
    state = np.concatenate([np.array(xs), loop.controller.x0(meas)])
    inputs = np.array([Fh, 0.0])
    d = loop.sys.dynamics(0.0, state, inputs)
    scales = _state_scales(loop, m)
    res = float(np.max(np.abs(d) / np.maximum(scales, 1e-300)))
    y = loop.sys.output(0.0, state, inputs)
    return OperatingPoint(x=x, v=0.0, p=p, T=T0, m=m, Fh=Fh, Fe=float(y[5]), Fa=float(y[4]),
                          state=state, inputs=inputs, residual=res)


def _operating_point_double(s, loop: ClosedLoop, x: float, Fe: float, stop: float
                            ) -> OperatingPoint:
    """:func:`operating_point` of a double-acting actuator (docs/physics.md §10).

    ``closed``: both chambers' initial masses at ``T0``. ``force_scaling``: the force
    ``Fa = -Fh - Fe`` leaves one degree of freedom, the pressure level; the cap side keeps
    the scenario's initial pressure and the rod side takes ``p2 = (p A1 - Patm Ar - Fa)/A2``.
    """
    par = loop.model.named
    A1, A2, patm, ps, T0, R = par.A1, par.A2, par.patm, par.ps, par.T0, par.R
    Ar = A1 - A2
    L1, L2 = par.L0 + x, par.L2 + par.stroke - x
    ini = s.actuator.initial
    if s.controller.type == "closed":
        T1i = s.initial_temperature
        T2i = s.ambient.T if ini.T_rod is None else ini.T_rod
        p2i = s.ambient.p if ini.p_rod is None else ini.p_rod
        m = ini.p * A1 * (par.L0 + ini.x) / (R * T1i)
        m2 = p2i * A2 * (par.L2 + par.stroke - ini.x) / (R * T2i)
        p, p2 = m * R * T0 / (A1 * L1), m2 * R * T0 / (A2 * L2)
        Fa = p * A1 - p2 * A2 - patm * Ar
        Fh = -Fa - Fe - stop
    else:
        rho = loop.controller.rho
        Fh = -(Fe + stop) / (rho + 1.0)
        Fa = -Fh - Fe - stop
        p = ini.p
        p2 = (p * A1 - patm * Ar - Fa) / A2
        if not patm * (1.0 - 1e-9) <= p2 < ps:  # at Patm to round-off: a vented rod side
            raise LinearisationError(
                f"equilibrium at x = {x:g} m with the cap side at p = {p:.6g} Pa needs the rod "
                f"side at p2 = {p2:.6g} Pa, outside (Patm, Ps) = ({patm:g}, {ps:g}) Pa: "
                f"change actuator.initial.p")
        m, m2 = p * A1 * L1 / (R * T0), p2 * A2 * L2 / (R * T0)
    meas = Measurement(t=0.0, x=x, v=0.0, p=p, T=T0, Fh=Fh, Fe=Fe, p2=p2)
    lag = par.tau > 0.0
    xs = ([x, 0.0, m, T0] + ([0.0] if lag else []) + [m2, T0]
          + ([0.0] if lag and par.valve_config == 2.0 else []))
    state = np.concatenate([np.array(xs), loop.controller.x0(meas)])
    inputs = np.array([Fh, 0.0])
    d = loop.sys.dynamics(0.0, state, inputs)
    res = float(np.max(np.abs(d) / np.maximum(_state_scales(loop, m), 1e-300)))
    y = loop.sys.output(0.0, state, inputs)
    return OperatingPoint(x=x, v=0.0, p=p, T=T0, m=m, Fh=Fh, Fe=float(y[5]), Fa=float(y[4]),
                          state=state, inputs=inputs, residual=res, p2=p2, m2=m2)


def jacobians(sys, x0: np.ndarray, u0: np.ndarray, x_scales: np.ndarray,
              u_scales: np.ndarray, rel_step: float = 1e-6):
    """``(A, B, C, D)`` of ``sys`` at ``(x0, u0)`` by central differences.

    Step ``rel_step * scale`` per state and input (units of each), so a state of 1e-4 kg
    and one of 300 K are both perturbed by a millionth of their scale.
    """
    n, k = len(x0), len(u0)
    g0 = sys.output(0.0, x0, u0)
    A = np.zeros((n, n))
    B = np.zeros((n, k))
    C = np.zeros((len(g0), n))
    D = np.zeros((len(g0), k))
    for j in range(n):
        h = rel_step * x_scales[j]
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (sys.dynamics(0.0, x0 + e, u0) - sys.dynamics(0.0, x0 - e, u0)) / (2 * h)
        C[:, j] = (sys.output(0.0, x0 + e, u0) - sys.output(0.0, x0 - e, u0)) / (2 * h)
    for j in range(k):
        h = rel_step * u_scales[j]
        e = np.zeros(k)
        e[j] = h
        B[:, j] = (sys.dynamics(0.0, x0, u0 + e) - sys.dynamics(0.0, x0, u0 - e)) / (2 * h)
        D[:, j] = (sys.output(0.0, x0, u0 + e) - sys.output(0.0, x0, u0 - e)) / (2 * h)
    return A, B, C, D


# ------------------------------------------------------------------------- analysis


@dataclass
class LinearResult:
    """The linear passivity analysis of one scenario (SI units, frequencies in Hz).

    Attributes
    ----------
    scenario, controller : str
    rho, ML, M_env : float
        Supply-rate gain, ``ML = Mp + Mv`` kg and the carried environment mass kg.
    op : OperatingPoint
    ss : control.StateSpace
        The linearised closed loop (inputs ``Fh, Fe_ext``; outputs as :class:`ClosedLoop`).
    Y_h : control.StateSpace
        ``v / Fh``, m/(N s): the admittance the human feels.
    Y : control.StateSpace
        ``v / ((rho+1) Fh)``: the scaled port of the supply rate.
    freqs : ndarray
        Frequency grid, Hz.
    Yh_jw, Y_jw, ideal_jw : ndarray (complex)
        ``Y_h``, ``Y`` and the ideal admittance (module docstring) on the grid.
    poles : ndarray (complex)
        Closed-loop poles, 1/s.
    positive_real : dict
        ``min_re`` (min of ``Re Y(jw)``, m/(N s)), ``f_min`` Hz, ``first_negative_hz`` (the
        lowest grid frequency with ``Re Y < 0``, or None), ``passes`` (``min_re >= -1e-12
        max|Y|``).
    passivity : dict
        ``available`` (cvxopt importable), ``ispassive``, ``input_ff_index``,
        ``output_fb_index`` (None when skipped), ``note``.
    ideal_deviation : dict
        Largest relative deviation of ``Y_h`` from the ideal in magnitude and phase (deg)
        over 0.1-10 Hz, and the ideal model's parameters.
    continuous_limit : dict or None
        The positive-real check of the same loop with a control period of 1e-6 s (the
        ideal continuous controller), to tell the law from its sampling.
    nonlinear : list of dict
        Filled by :func:`check_nonlinear`.
    caveats : list of str
        Where the linear model is known not to represent the nonlinear one.
    period : float
        The control period s of the model's sampling approximations.
    u_op : float
        The valve command at the operating point (-1..1).
    trust_reason : str or None
        Why the result is not trusted (set by :func:`check_nonlinear` when its sine check
        disagrees beyond its tolerance), None when it is or was not checked.
    """

    scenario: str
    controller: str
    rho: float
    ML: float
    M_env: float
    op: OperatingPoint
    ss: object
    Y_h: object
    Y: object
    freqs: np.ndarray
    Yh_jw: np.ndarray
    Y_jw: np.ndarray
    ideal_jw: np.ndarray
    poles: np.ndarray
    positive_real: dict
    passivity: dict
    ideal_deviation: dict
    ideal_params: dict
    continuous_limit: dict | None = None
    nonlinear: list = field(default_factory=list)
    caveats: list = field(default_factory=list)
    period: float = 0.0
    u_op: float = 0.0
    trust_reason: str | None = None

    @property
    def trusted(self) -> bool:
        """False when the nonlinear sine check disagreed beyond its tolerance."""
        return self.trust_reason is None

    def admittance(self, f_hz) -> np.ndarray:
        """``Y_h(j 2 pi f)`` m/(N s) at frequencies ``f_hz`` Hz."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return np.array([complex(self.Y_h(2j * math.pi * fi)) for fi in f])

    def to_json(self) -> dict:
        """Plain data for ``linear.json``."""
        def cplx(z):
            return [float(np.real(z)), float(np.imag(z))]

        return {
            "scenario": self.scenario, "controller": self.controller, "rho": self.rho,
            "ML": self.ML, "M_env": self.M_env, "operating_point": self.op.to_json(),
            "states": list(self.ss.state_labels), "poles": [cplx(p) for p in self.poles],
            **pole_summary(self.poles),
            "positive_real": self.positive_real, "passivity": self.passivity,
            "ideal": self.ideal_params, "ideal_deviation": self.ideal_deviation,
            "continuous_limit": self.continuous_limit,
            "admittance": {"freq_hz": self.freqs.tolist(),
                           "Yh_mag": np.abs(self.Yh_jw).tolist(),
                           "Yh_phase_deg": np.degrees(np.angle(self.Yh_jw)).tolist(),
                           "Y_re": np.real(self.Y_jw).tolist()},
            "nonlinear_check": self.nonlinear, "caveats": self.caveats,
            "checked": bool(self.nonlinear), "trusted": self.trusted,
            "trust_reason": self.trust_reason,
        }


NEUTRAL = 1.0e-3
"""Poles with ``|lambda| < NEUTRAL`` 1/s are neutral (the position at constant force)."""


def pole_summary(poles) -> dict:
    """``stable`` (every non-neutral pole in the open left half-plane), ``neutral`` (how
    many poles have ``|lambda| < NEUTRAL``) and ``slowest`` (the smallest ``|Re|`` 1/s of
    the others)."""
    poles = np.asarray(poles)
    neutral = np.abs(poles) < NEUTRAL
    rest = poles[~neutral]
    return {"stable": bool(np.all(np.real(rest) < 0.0)), "neutral": int(np.count_nonzero(neutral)),
            "slowest": float(np.min(np.abs(np.real(rest)))) if rest.size else math.nan}


def _ideal(model: plant.PlantModel, x: float, rho: float, ML: float) -> dict:
    """Parameters of the ideal admittance (module docstring) at position ``x``."""
    from amplifier import environment, plant

    par = model.named
    Mp = par.Mp
    c = par.viscous + (par.coulomb / par.coulomb_velocity if par.coulomb > 0 else 0.0)
    Me = be = ke = 0.0
    for row in model.environment:
        kind = int(row[0])
        if kind == environment.MASS:
            Me += row[1]
        elif kind == environment.SPRING:
            ke += row[1]
            be += row[2]
        elif kind == environment.WALL and x > row[1]:
            ke += row[2]
            be += row[3]
    return {"rho": rho, "ML": ML, "Mp": Mp, "M_env": Me, "friction_slope": c,
            "env_damping": be, "env_stiffness": ke,
            "effective_mass": (ML + Me) / (rho + 1.0),
            "formula": "(rho+1) s / ((ML + Me) s^2 + (be + (ML/Mp) c) s + ke)"}


def _ideal_jw(p: dict, w: np.ndarray) -> np.ndarray:
    s = 1j * w
    den = (p["ML"] + p["M_env"]) * s * s + (p["env_damping"] + p["ML"] / p["Mp"] * p["friction_slope"]) * s \
        + p["env_stiffness"]
    return (p["rho"] + 1.0) * s / den


def split_neutral(A, B, C, D, threshold: float = 1e-3):
    """Separate the modes with ``|lambda| <= threshold`` 1/s from the rest (exact, modal).

    An ordered real Schur form and a Sylvester equation block-diagonalise ``A``; the
    system is the sum of the fast part ``(A1, B1, C1, D)`` and the neutral part ``(A2, B2,
    C2)``. The closed loop has such a mode: the piston position at constant pressure (the
    controller holds the force whatever ``x``), which ``v/Fh`` neither sees nor drives.

    Returns
    -------
    (A1, B1, C1, D), (A2, B2, C2)
    """
    from scipy import linalg

    T, Z, k = linalg.schur(A, output="real", sort=lambda re, im: abs(complex(re, im)) > threshold)
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = linalg.solve_sylvester(T11, -T22, -T12) if k < A.shape[0] else np.zeros((k, 0))
    Bt, Ct = Z.T @ B, C @ Z
    B1 = Bt[:k] - X @ Bt[k:]
    C1 = Ct[:, :k]
    C2 = Ct[:, :k] @ X + Ct[:, k:]
    return (T11, B1, C1, D), (T22, Bt[k:], C2)


def passivity_indices(A, B, C, D, scales) -> dict:
    """``control.ispassive`` and the passivity indices of a SISO port, or why skipped.

    The state is scaled by ``scales`` (the LMIs are hopeless with a chamber mass of 1e-4 kg
    beside a pressure of 1e5 Pa) and the neutral modes are removed (:func:`split_neutral`),
    since a pole at 0 leaves the passivity LMI without a strictly feasible point.
    """
    import control

    try:
        import cvxopt  # noqa: F401
    except ImportError:
        return {"available": False, "ispassive": None, "input_ff_index": None,
                "output_fb_index": None,
                "note": "cvxopt is not installed: control.ispassive, get_input_ff_index and "
                        "get_output_fb_index need it (LMI solver); skipped"}
    Dm = np.diag(scales)
    Di = np.diag(1.0 / scales)
    (A1, B1, C1, D1), (A2, B2, C2) = split_neutral(Di @ A @ Dm, Di @ B, C @ Dm, D)
    sysr = control.ss(A1, B1, C1, D1)
    out = {"available": True, "note": "", "removed_neutral_modes": int(A2.shape[0]),
           "removed_mode_residue": float(np.max(np.abs(C2 @ B2))) if A2.size else 0.0}
    for key, fn in (("ispassive", control.ispassive),
                    ("input_ff_index", control.get_input_ff_index),
                    ("output_fb_index", control.get_output_fb_index)):
        try:
            val = fn(sysr)
            out[key] = bool(val) if key == "ispassive" else float(val)
        except Exception as exc:  # an infeasible or ill-conditioned LMI raises
            out[key] = None
            out["note"] += f"{key}: {type(exc).__name__}: {exc}; "
    return out


def analyse(s, x_op: float | None = None, freqs=None, indices: bool = True,
            period: float | None = None, continuous_limit: bool = True) -> LinearResult:
    """Linearise the closed loop of scenario ``s`` about its equilibrium at ``x_op`` m.

    Parameters
    ----------
    s : Scenario
    x_op : float, optional
        Operating position m (default: the scenario's initial position).
    freqs : array_like, optional
        Frequencies Hz of the reports (default: 400 points log-spaced over 0.01-100 Hz).
    indices : bool
        Try ``control.ispassive`` and the passivity indices (need cvxopt).
    period : float, optional
        Control period s of the continuous approximations (default: the scenario's). A
        tiny period (1e-6 s) approximates the ideal continuous controller.
    continuous_limit : bool
        Also run the positive-real check with a period of 1e-6 s
        (:attr:`LinearResult.continuous_limit`).

    Returns
    -------
    LinearResult
    """
    import control

    loop = closed_loop(s, period)
    op = operating_point(s, loop, x_op)
    par = loop.model.named
    x_sc = _state_scales(loop, op.m)
    A, B, C, D = jacobians(loop.sys, op.state, op.inputs, x_sc, np.array([10.0, 10.0]))
    ss = control.ss(A, B, C, D, states=list(loop.sys.state_labels), inputs=["Fh", "Fe_ext"],
                    outputs=["v", "x", "p", "T", "Fa", "Fe", "u"], name="closed_loop_lin")
    rho = loop.controller.rho
    ML = par.Mp + loop.controller.virtual_mass
    Y_h = control.ss(A, B[:, :1], C[:1, :], D[:1, :1], name="Y_h")
    Y = control.ss(A, B[:, :1] / (rho + 1.0), C[:1, :], D[:1, :1] / (rho + 1.0), name="Y")
    f = (np.logspace(math.log10(FREQ_RANGE_HZ[0]), math.log10(FREQ_RANGE_HZ[1]), 400)
         if freqs is None else np.asarray(freqs, dtype=float))
    w = 2.0 * math.pi * f
    Yh_jw = _freqresp(A, B[:, 0], C[0], D[0, 0], w)
    Y_jw = Yh_jw / (rho + 1.0)
    ideal = _ideal(loop.model, op.x, rho, ML)
    ideal_jw = _ideal_jw(ideal, w)
    band = (f >= 0.1) & (f <= 10.0)
    ratio = Yh_jw[band] / ideal_jw[band]
    deviation = {"band_hz": [0.1, 10.0],
                 "max_rel_magnitude": float(np.max(np.abs(np.abs(ratio) - 1.0))),
                 "max_phase_deg": float(np.max(np.abs(np.degrees(np.angle(ratio)))))}
    re = np.real(Y_jw)
    i = int(np.argmin(re))
    neg = np.nonzero(re < 0.0)[0]
    pr = {"min_re": float(re[i]), "f_min": float(f[i]),
          "first_negative_hz": float(f[neg[0]]) if neg.size else None,
          "passes": bool(re[i] >= -1e-12 * float(np.max(np.abs(Y_jw)))),
          "definition": "Re{Y(jw)} >= 0 on the grid, Y = v / ((rho+1) Fh)"}
    pas = passivity_indices(A, B[:, :1] / (rho + 1.0), C[:1, :], D[:1, :1] / (rho + 1.0),
                            x_sc) if indices else {"available": None, "ispassive": None,
                                                "input_ff_index": None, "output_fb_index": None,
                                                "note": "not requested"}
    cont = None
    if continuous_limit and s.controller.type != "closed":
        c = analyse(s, x_op, f, indices=False, period=1e-6, continuous_limit=False)
        cont = dict(c.positive_real, period=1e-6)
    caveats = []
    fr = s.actuator.friction
    if fr.coulomb > 0.0:
        caveats.append(
            f"Coulomb friction ({fr.coulomb:g} N) linearises at v = 0 to a damper of "
            f"Fc / coulomb_velocity = {fr.coulomb / fr.coulomb_velocity:.4g} N s/m: the linear "
            f"model holds only for velocities well below {fr.coulomb_velocity:g} m/s")
    if s.valve.time_constant > 0.0:
        caveats.append("the valve's spool lag puts the kink of the valve characteristic behind "
                       "a state: the linear model is only indicative")
    return LinearResult(caveats=caveats, scenario=s.name, controller=s.controller.type, rho=rho, ML=ML,
                        M_env=ideal["M_env"], op=op, ss=ss, Y_h=Y_h, Y=Y, freqs=f, Yh_jw=Yh_jw,
                        Y_jw=Y_jw, ideal_jw=ideal_jw, poles=np.linalg.eigvals(A),
                        positive_real=pr, passivity=pas, ideal_deviation=deviation,
                        ideal_params=ideal, continuous_limit=cont, period=loop.period,
                        u_op=float(loop.sys.output(0.0, op.state, op.inputs)[6]))


def _freqresp(A, b, c, d, w) -> np.ndarray:
    """``c (jw I - A)^-1 b + d`` for each ``w`` rad/s (SISO)."""
    n = A.shape[0]
    I = np.eye(n)
    return np.array([c @ np.linalg.solve(1j * wi * I - A, b) + d for wi in w])


# ------------------------------------------------------------- nonlinear cross-check


def _steady_initial(res: LinearResult, f_hz: float, amplitude: float) -> np.ndarray:
    """Closed-loop state at ``t = 0`` of the steady sine response to ``amplitude sin(wt)``."""
    A, B = res.ss.A, res.ss.B[:, 0]
    X = np.linalg.solve(2j * math.pi * f_hz * np.eye(A.shape[0]) - A, B) * amplitude
    return res.op.state + np.imag(X)


def sine_scenario(s, res: LinearResult, f_hz: float, amplitude: float, periods: float):
    """Scenario ``s`` driven by ``Fh = Fh_op + amplitude sin(2 pi f t)`` from its steady state.

    The initial ``x, v, p, T`` are the operating point plus the linear steady-state
    response at ``t = 0``, so the transient (the slow friction pole) is small.
    """
    from amplifier import assemble, plant
    from amplifier import scenario

    x0 = _steady_initial(res, f_hz, amplitude)
    par = assemble.plant_model(s).named
    x, v, m, T = x0[0], x0[1], x0[2], x0[3]
    p = m * par.R * T / (par.A1 * (par.L0 + x))
    data = scenario.to_dict(s)
    data["human"] = {"model": "force", "force": {"type": "sine", "amplitude": float(amplitude),
                                                 "frequency": float(f_hz),
                                                 "offset": float(res.op.Fh), "phase": 0.0}}
    data["actuator"]["initial"] = {"x": float(x), "v": float(v), "p": float(p), "T": float(T)}
    if par.actuator != 0.0:  # the rod side's states follow the plant's (docs/physics.md §10)
        i = 5 if par.tau > 0.0 else 4
        m2, T2 = x0[i], x0[i + 1]
        p2 = m2 * par.R * T2 / (par.A2 * (par.L2 + par.stroke - x))
        data["actuator"]["initial"].update(p_rod=float(p2), T_rod=float(T2))
    data["simulation"]["duration"] = float(periods / f_hz)
    rate = max(float(data["simulation"]["output_rate"]), 200.0 * f_hz)
    data["simulation"]["output_rate"] = rate
    data.pop("controllers", None)
    data["name"] = f"{s.name}-linear-check"
    return scenario.from_dict(data, source=f"{s.name} (linear check)", base_dir=s.base_dir)


def fit_sine(t: np.ndarray, y: np.ndarray, f_hz: float) -> complex:
    """Complex amplitude ``Y`` with ``y ~ Im(Y e^{j w t}) + c`` by least squares."""
    w = 2.0 * math.pi * f_hz
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(M, y, rcond=None)[0]
    # a sin + b cos = Im((a + j b) e^{jwt})
    return complex(a, b)


SMALL_SIGNAL = 0.1
"""The sine check's excursions at most this fraction of the distance from the operating
point to the nearest kink or bound of the nonlinear loop (:func:`small_signal_limits`)."""

CHECK_GAIN_TOLERANCE = 0.05
"""Relative gain error of the sine check above which the linear result is not trusted, at
low frequency; :func:`check_tolerances` adds the sampling approximation's own error."""

CHECK_PHASE_TOLERANCE_DEG = 3.0
"""Phase error deg of the sine check above which the linear result is not trusted, at low
frequency (plus the sampling approximation's error, :func:`check_tolerances`)."""


def _response(res: LinearResult, f_hz: float) -> dict:
    """The linear loop's response per N of human force at ``f_hz`` Hz: ``x`` m/N, ``v``
    m/(N s), ``p`` Pa/N and ``u`` 1/N (magnitudes; the ``ss`` outputs of :func:`analyse`)."""
    A, B, C, D = res.ss.A, res.ss.B, res.ss.C, res.ss.D
    w = np.array([2.0 * math.pi * f_hz])
    rows = {"v": 0, "x": 1, "p": 2, "u": 6}
    return {k: float(abs(_freqresp(A, B[:, 0], C[i], D[i, 0], w)[0])) for k, i in rows.items()}


def small_signal_limits(s, res: LinearResult, f_hz: float) -> dict:
    """The largest force amplitude N per nonlinearity that keeps the sine check linear.

    Each limit is :data:`SMALL_SIGNAL` times the distance from the operating point to a kink
    or bound, divided by the linear response per N at ``f_hz`` Hz (:func:`_response`):

    - ``wall``: the position's distance to each wall's edge (inside a contact: its depth),
      and inside a damped contact the velocity at which the wall would pull (``k d / c``),
      where it lets go (docs/physics.md §5);
    - ``end_stop``: the distance to the end stops at ``0`` and ``stroke``;
    - ``valve``: the command's distance to saturation, ``1 - |u|`` (§3);
    - ``pressure``: the cap-side pressure's distance to ``Patm`` and ``Ps``, where the
      valve's flow vanishes (§3).

    Returns
    -------
    dict
        ``name -> N`` (``inf`` where a nonlinearity is out of reach); 0 when the operating
        point sits on a kink.
    """
    from amplifier import assemble, environment

    op = res.op
    model = assemble.plant_model(s)
    named = model.named
    r = _response(res, f_hz)
    limits: dict[str, float] = {}

    def limit(name: str, distance: float, per_newton: float) -> None:
        value = math.inf if per_newton <= 0.0 else SMALL_SIGNAL * max(distance, 0.0) / per_newton
        limits[name] = min(limits.get(name, math.inf), value)

    for row in model.environment:
        if int(row[0]) == environment.WALL:
            position, k, c = float(row[1]), float(row[2]), float(row[3])
            limit("wall", abs(op.x - position), r["x"])
            if op.x > position and c > 0.0:
                limit("wall", k * (op.x - position) / c, r["v"])
    limit("end_stop", min(op.x, named.stroke - op.x), r["x"])
    limit("valve", 1.0 - abs(res.u_op), r["u"])
    limit("pressure", min(op.p - named.patm, named.ps - op.p), r["p"])
    return limits


def check_tolerances(f_hz: float, period: float) -> tuple[float, float]:
    """``(relative gain, phase deg)`` the sine check may disagree by at ``f_hz`` Hz.

    :data:`CHECK_GAIN_TOLERANCE` and :data:`CHECK_PHASE_TOLERANCE_DEG`, plus the error of
    the model's first-order stand-in ``1/(1 + s Ts/2)`` for the half-period delay of the
    sample-and-hold (module docstring): with ``phi = w Ts/2``, ``phi^2/2`` in gain and
    ``phi^3/3`` rad in phase, each counted twice (the hold and the backward difference).
    """
    phi = math.pi * f_hz * period
    return (CHECK_GAIN_TOLERANCE + phi * phi,
            CHECK_PHASE_TOLERANCE_DEG + math.degrees(2.0 * phi ** 3 / 3.0))


def check_nonlinear(s, res: LinearResult, frequencies=(0.2, 1.0, 5.0),
                    x_amplitude: float = 2.0e-3, settle_periods: float = 1.0,
                    fit_periods: float = 2.0, option: str = "frequencies") -> list[dict]:
    """Compare small sine responses of the nonlinear sampled loop with the linear one.

    At each frequency the force amplitude is the one the linear model predicts for a
    position amplitude of ``x_amplitude`` m, or less where that would leave the small-signal
    region at the operating point (:func:`small_signal_limits`: a wall's edge, an end stop,
    valve saturation, the supply or ambient pressure); the simulation starts on the linear
    steady state, runs ``settle_periods + fit_periods`` periods, and the velocity over the
    last ``fit_periods`` is fitted at the forcing frequency. A row whose gain or phase error
    exceeds :func:`check_tolerances`, or whose simulation did not end ``ok``, marks the
    result as not trusted (``res.trusted``, ``res.trust_reason``).

    Returns
    -------
    list of dict
        Per frequency: ``f`` Hz, ``amplitude`` N, ``limited_by`` (what set it:
        ``position`` for ``x_amplitude``, else a key of :func:`small_signal_limits`),
        ``linear`` and ``nonlinear`` gain m/(N s) and phase deg of ``v/Fh``,
        ``gain_error`` (relative), ``phase_error_deg``, ``tolerance_gain``,
        ``tolerance_phase_deg``, ``within_tolerance``, ``status`` of the simulation. Also
        stored in ``res.nonlinear``.

    Raises
    ------
    amplifier.scenario.ScenarioError
        A frequency whose sine scenario cannot run (too slow or too fast for the limits on
        samples), one line naming ``option`` (``--frequencies`` under ``hpa linear``) and
        the frequency, not the derived scenario's fields.
    KeyboardInterrupt
        Ctrl-C or SIGTERM during a simulation: the check has no result.
    """
    from amplifier import simulation
    from amplifier.scenario import ScenarioError

    rows = []
    problems = []
    for f in frequencies:
        Yl = complex(res.admittance(f)[0])
        w = 2.0 * math.pi * f
        limits = {"position": x_amplitude * w / abs(Yl), **small_signal_limits(s, res, f)}
        by = min(limits, key=limits.get)
        amp = limits[by]
        tol_gain, tol_phase = check_tolerances(f, res.period)
        row = {"f": float(f), "amplitude": float(amp), "limited_by": by,
               "tolerance_gain": tol_gain, "tolerance_phase_deg": tol_phase}
        if not amp > 0.0:
            row.update(status="skipped", within_tolerance=False)
            rows.append(row)
            problems.append(f"{f:g} Hz: the operating point sits on a kink ({by}), no "
                            f"small-signal amplitude")
            continue
        periods = settle_periods + fit_periods
        try:
            sc = sine_scenario(s, res, f, amp, periods)
        except ScenarioError as exc:  # what the derived run asks for, not its fields
            why = exc.problems[0].split(": ", 2)[-1].split("; ")[0].split(" (from ")[0]
            raise ScenarioError([f"{s.source}: {option} {f:g}: a sine check at {f:g} Hz "
                                 f"({periods:g} periods, {periods / f:.3g} s) cannot run: "
                                 f"{why}; choose other frequencies"]) from None
        tr = simulation.simulate(sc)
        t, v = tr.columns["t"], tr.columns["v"]
        sel = t >= settle_periods / f - 1e-12
        Yn = fit_sine(t[sel], v[sel], f) / amp
        gain_error = abs(Yn) / abs(Yl) - 1.0
        phase_error = math.degrees(np.angle(Yn / Yl))
        ok = tr.status == "ok" and abs(gain_error) <= tol_gain and abs(phase_error) <= tol_phase
        row.update(status=tr.status, linear_gain=abs(Yl),
                   linear_phase_deg=math.degrees(np.angle(Yl)), nonlinear_gain=abs(Yn),
                   nonlinear_phase_deg=math.degrees(np.angle(Yn)), gain_error=gain_error,
                   phase_error_deg=phase_error, within_tolerance=bool(ok),
                   wall_time=tr.solver.get("wall_time"))
        rows.append(row)
        if not ok:
            problems.append(f"{f:g} Hz: gain error {100 * gain_error:+.3g} % (tolerance "
                            f"{100 * tol_gain:.3g} %), phase error {phase_error:+.3g} deg "
                            f"(tolerance {tol_phase:.3g} deg)"
                            + ("" if tr.status == "ok" else f", simulation {tr.status}"))
    res.nonlinear = rows
    res.trust_reason = (None if not problems else
                        "the nonlinear sine check does not bear the linear model out at "
                        + "; ".join(problems))
    return rows


# ------------------------------------------------------------------------- outputs


def plot_admittance(res: LinearResult, path: Path) -> Path:
    """Bode plot of ``Y_h = v/Fh`` with the ideal law, and ``Re Y(jw)`` (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 8.5), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    f = res.freqs
    ax1.loglog(f, np.abs(res.Yh_jw), label="linearised closed loop")
    ax1.loglog(f, np.abs(res.ideal_jw), "--", label="ideal law " + res.ideal_params["formula"])
    Me = res.ideal_params["effective_mass"]
    ax1.loglog(f, 1.0 / (2 * math.pi * f * Me), ":", color="grey",
               label=f"1/(M s), M = (ML+Me)/(rho+1) = {Me:.3g} kg")
    for row in res.nonlinear:
        if "nonlinear_gain" in row:
            ax1.loglog(row["f"], row["nonlinear_gain"], "ko" if row["within_tolerance"] else "rx")
            ax2.semilogx(row["f"], row["nonlinear_phase_deg"],
                         "ko" if row["within_tolerance"] else "rx")
    if res.nonlinear:
        ax1.plot([], [], "ko", label="nonlinear sampled loop (sine fits)")
        if not res.trusted:
            ax1.plot([], [], "rx", label="sine fit beyond tolerance: NOT TRUSTED")
    ax1.set_ylabel("|v/Fh|  [m/(N s)]")
    ax1.legend(fontsize=8)
    ax1.grid(True, which="both", alpha=0.3)
    ax1.set_title(f"{res.scenario} / {res.controller}: admittance v/Fh felt by the human at "
                  f"x = {res.op.x:.4g} m, Fh = {res.op.Fh:.4g} N", fontsize=10)
    ax2.semilogx(f, np.degrees(np.angle(res.Yh_jw)))
    ax2.semilogx(f, np.degrees(np.angle(res.ideal_jw)), "--")
    ax2.set_ylabel("phase [deg]")
    ax2.grid(True, which="both", alpha=0.3)
    ax3.semilogx(f, np.real(res.Y_jw), label="Re Y(jw)")
    ax3.axhline(0.0, color="k", lw=0.8)
    ax3.set_yscale("symlog", linthresh=1e-6 * float(np.max(np.abs(res.Y_jw))))
    i = int(np.argmin(np.real(res.Y_jw)))
    ax3.plot(f[i], np.real(res.Y_jw[i]), "rv",
             label=f"min {np.real(res.Y_jw[i]):.3g} at {f[i]:.3g} Hz")
    ax3.legend(fontsize=8)
    ax3.set_ylabel("Re Y(jw), Y = v/((rho+1)Fh)\n[m/(N s)], symlog")
    ax3.set_xlabel("frequency [Hz]")
    ax3.grid(True, which="both", alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def markdown(res: LinearResult) -> str:
    """``linear.md``: the verdicts first, then the numbers."""
    pr, pas, op = res.positive_real, res.passivity, res.op
    ps = pole_summary(res.poles)
    lines = [f"# Linear passivity analysis: {res.scenario} / {res.controller}", ""]
    if not res.trusted:
        lines += [f"> **Not trusted:** {res.trust_reason}. The small-signal model does not "
                  f"represent the nonlinear loop at this operating point; the verdicts below "
                  f"are the linear model's only.", ""]
    lines += [f"> Caveat: {c}." for c in res.caveats] + ([""] if res.caveats else [])
    lines.append(f"- Positive real scaled port (Re Y(jw) >= 0, Y = v/((rho+1) Fh), "
                 f"{res.freqs[0]:g}-{res.freqs[-1]:g} Hz): **{'yes' if pr['passes'] else 'NO'}**, "
                 f"min Re Y = {pr['min_re']:.4g} m/(N s) at {pr['f_min']:.4g} Hz"
                 + (f", Re Y < 0 from {pr['first_negative_hz']:.4g} Hz"
                    if pr.get("first_negative_hz") is not None else ""))
    if res.continuous_limit:
        cl = res.continuous_limit
        lines.append(f"- Same loop with a 1e-6 s control period (the continuous law): positive real "
                     f"**{'yes' if cl['passes'] else 'NO'}**, min Re Y = {cl['min_re']:.4g} m/(N s) "
                     f"at {cl['f_min']:.4g} Hz")
    lines.append(f"- Closed loop stable: **{'yes' if ps['stable'] else 'NO'}** "
                 f"(slowest pole {ps['slowest']:.4g} 1/s; {ps['neutral']} neutral pole(s), "
                 f"|lambda| < {NEUTRAL:g} 1/s: the position at constant force)")
    if pas.get("available"):
        lines.append(f"- control.ispassive: {pas['ispassive']}; input feed-forward index "
                     f"{pas['input_ff_index']}; output feedback index {pas['output_fb_index']}")
    else:
        lines.append(f"- control.ispassive / passivity indices: skipped ({pas['note']})")
    lines += ["", "## Operating point", "",
              f"x = {op.x:.6g} m, v = 0, p = {op.p:.6g} Pa, T = {op.T:.6g} K, m = {op.m:.6g} kg; "
              f"Fh = {op.Fh:.6g} N, Fe = {op.Fe:.6g} N, Fa = {op.Fa:.6g} N "
              f"(rest residual {op.residual:.2e} 1/s)", "",
              "## Ideal law", "",
              f"{res.ideal_params['formula']} with rho = {res.rho:g}, ML = {res.ML:g} kg, "
              f"Me = {res.M_env:g} kg, c = {res.ideal_params['friction_slope']:g} N s/m: the human "
              f"feels a mass of {res.ideal_params['effective_mass']:.4g} kg. Largest deviation of "
              f"the linearised loop over 0.1-10 Hz: {100 * res.ideal_deviation['max_rel_magnitude']:.3g} % "
              f"in magnitude, {res.ideal_deviation['max_phase_deg']:.3g} deg in phase.", "",
              "## Poles (1/s)", "",
              ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in sorted(res.poles, key=lambda z: z.real)),
              ""]
    if res.nonlinear:
        lines += ["## Nonlinear check (sampled simulation vs linear model)", "",
                  f"The force amplitude keeps the response small-signal: at most "
                  f"{SMALL_SIGNAL:g} of the way to the nearest kink or bound (a wall's edge, "
                  f"an end stop, valve saturation, Patm or Ps), and at most the amplitude of "
                  f"a 2 mm motion (`limited by`).", "",
                  "| f Hz | force amplitude N | limited by | linear gain m/(N s) | "
                  "nonlinear gain | gain error | linear phase deg | nonlinear phase deg | "
                  "phase error deg | within tolerance |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in res.nonlinear:
            if r["status"] == "skipped":
                lines.append(f"| {r['f']:g} | 0 | {r['limited_by']} | | | | | | | **no** |")
                continue
            lines.append(f"| {r['f']:g} | {r['amplitude']:.4g} | {r['limited_by']} | "
                         f"{r['linear_gain']:.5g} | "
                         f"{r['nonlinear_gain']:.5g} | {100 * r['gain_error']:+.2f} % | "
                         f"{r['linear_phase_deg']:.2f} | {r['nonlinear_phase_deg']:.2f} | "
                         f"{r['phase_error_deg']:+.2f} | "
                         f"{'yes' if r['within_tolerance'] else '**no**'} "
                         f"({100 * r['tolerance_gain']:.3g} %, {r['tolerance_phase_deg']:.3g} deg) |")
        lines.append("")
    lines += ["![admittance](admittance.png)", ""]
    return "\n".join(lines)


def write(res: LinearResult, out: Path) -> list[Path]:
    """Write ``linear.json``, ``linear.md`` and ``admittance.png`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pj = out / "linear.json"
    pj.write_text(json.dumps(res.to_json(), indent=2) + "\n", encoding="utf-8")
    pm = out / "linear.md"
    pm.write_text(markdown(res), encoding="utf-8")
    return [pj, pm, plot_admittance(res, out / "admittance.png")]

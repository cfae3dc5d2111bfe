"""The integrator loop: plant + controller + human + environment -> :class:`Trajectory`.

The controller is sampled with sample-and-hold at ``simulation.control_rate``; the plant
is integrated one hold interval at a time by :func:`amplifier.integrate.interval` (one
RK4 step checked by its embedded estimate, or adaptive Dormand-Prince: ``simulation.method``),
so every step ends on a control or output sample (docs/physics.md §9). The measurement at a
sample is the last stage of the interval before; the evaluation with the new command is
both the recorded outputs and the first stage of the next interval. A ``null`` control rate
samples the controller every ``CONTINUOUS_PERIOD`` s, continuous for the plant's bandwidth.
The exergy books and the supply-rate integral are quadrature states of the plant
(:mod:`amplifier.plant`), integrated with the same steps.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from amplifier import assemble, integrate, plant, profiles, recording
from amplifier import compiled as _compiled
from amplifier.integrate import IntegrationError, failure_message
from amplifier.physics import storage
from amplifier.trajectory import Trajectory
from controllers import registry
from controllers.base import Controller, Measurement

CONTINUOUS_PERIOD = 1.0e-4
"""Hold interval s used when ``simulation.control_rate`` is null."""


class SensorModel:
    """The controller's view of the true measurements (the scenario's ``sensors`` section).

    Delay: the controller gets the measurement taken ``round(delay / period)`` control
    periods earlier (the first one until there is such a sample). Noise: seeded Gaussian,
    one draw per channel per sample, whatever the standard deviations, so the same seed
    gives the same run. Without a temperature sensor the controller gets ``T = nan``.
    Ideal sensors (the default) return the measurement itself. The monitor never sees this.
    """

    CHANNELS = ("x", "v", "p", "T", "Fh", "Fe")

    def __init__(self, cfg, period: float):
        self.ideal = cfg is None or cfg == type(cfg)()
        if self.ideal:
            return
        self.n_delay = max(0, int(round(cfg.delay / period))) if period > 0.0 else 0
        self.std = np.array([getattr(cfg.noise, c) for c in self.CHANNELS], dtype=float)
        self.rng = np.random.default_rng(cfg.seed)
        self.temperature = cfg.temperature_measured
        self.buffer: deque = deque(maxlen=self.n_delay + 1)

    def __call__(self, m: Measurement) -> Measurement:
        if self.ideal:
            return m
        self.buffer.append(m)
        src = self.buffer[0]
        n = self.rng.standard_normal(len(self.CHANNELS)) * self.std
        return Measurement(t=m.t, x=src.x + n[0], v=src.v + n[1], p=src.p + n[2],
                           T=src.T + n[3] if self.temperature else math.nan,
                           Fh=src.Fh + n[4], Fe=src.Fe + n[5])


def sample_times(duration: float, output_rate: float, control_rate: float | None):
    """Merged grid of output and control sample times, s, with a flag for each kind.

    Returns ``(times, is_output, is_control)``; the grid starts at 0 and ends at
    ``duration``.
    """
    n_out = int(math.floor(duration * output_rate + 1e-9))
    t_out = np.arange(n_out + 1) / output_rate
    if t_out[-1] < duration - 1e-12:
        t_out = np.append(t_out, duration)
    rate = 1.0 / CONTINUOUS_PERIOD if control_rate is None else control_rate
    n_ctl = int(math.floor(duration * rate + 1e-9))
    t_ctl = np.arange(n_ctl + 1) / rate
    # rounded, merged and flagged without the temporaries of np.isin (long runs: memory)
    t_out = np.round(t_out, 12, out=t_out)
    t_ctl = np.round(t_ctl, 12, out=t_ctl)
    if t_out.shape == t_ctl.shape and np.array_equal(t_out, t_ctl):
        return t_out, np.ones(len(t_out), dtype=bool), np.ones(len(t_out), dtype=bool)
    times = np.union1d(t_out, t_ctl)
    is_out = np.zeros(len(times), dtype=bool)
    is_out[np.searchsorted(times, t_out)] = True
    is_ctl = np.zeros(len(times), dtype=bool)
    is_ctl[np.searchsorted(times, t_ctl)] = True
    return times, is_out, is_ctl


def tolerances(model: plant.PlantModel, y0: np.ndarray, rtol: float) -> np.ndarray:
    """Absolute tolerance per state, ``rtol`` times the state's natural scale (SI units)."""
    p = model.named
    A1, stroke, L0 = p.A1, p.stroke, p.L0
    m_ref = p.ps * A1 * (L0 + stroke) / (p.R * p.T0)
    e_ref = p.ps * A1 * stroke
    scale = np.full(plant.N_STATES, e_ref)  # the energies (J) of the books, and by row:
    named = plant.STATES.view(scale)
    named.x, named.v, named.m, named.T, named.a, named.air_in = stroke, 1.0, m_ref, p.T0, 1.0, m_ref
    return rtol * scale


def simulate(s, controller: Controller | None = None, progress=None, *,
             compiled: bool | None = None, derive=None) -> Trajectory:
    """Simulate scenario ``s`` (a validated :class:`amplifier.scenario.Scenario`).

    ``controller`` defaults to the scenario's. ``progress``, if given, is called with the
    simulated time s now and then. A solver failure or a non-physical state ends the run
    with ``status = "failed"`` and what was simulated up to then. ``compiled``: use the numba
    kernels of :mod:`amplifier.compiled` (None: when numba is installed; False: never).
    ``derive``: instead of :func:`columns`, ``derive(s, model, controller, fast)`` makes the
    function of the raw record's fields (``t, states, outputs, u, ref, ctrl``) whose mapping
    becomes the trajectory's columns, called once, or block by block for a long run (a
    sweep's compiled summary, :mod:`amplifier.summary`, returns none).
    """
    wall0 = time.perf_counter()
    sim = s.simulation
    period = 0.0 if sim.control_rate is None else 1.0 / sim.control_rate
    if controller is None:
        probe = assemble.plant_model(s)
        controller = registry.build(s.controller, assemble.plant_info(probe, period), s.base_dir)
    controller.reset()
    sense = SensorModel(getattr(s, "sensors", None), period or CONTINUOUS_PERIOD)
    model = assemble.plant_model(s, rho=controller.rho)
    P, hp, env = model.params, model.human_profile, model.environment
    y = assemble.initial_state(s, model)
    atol = tolerances(model, y, sim.rtol)
    times, is_out, is_ctl = sample_times(sim.duration, sim.output_rate, sim.control_rate)
    n_out = int(np.count_nonzero(is_out))

    # the samples: arrays, or memory-mapped temporary files for long runs (bounded memory)
    raw = recording.RawRecord(n_out, {"t": 1, "states": plant.N_STATES,
                                      "outputs": plant.N_OUTPUTS, "u": 1, "ref": 1, "ctrl": 1})
    rec_t, rec_states, rec_outputs = raw.arrays["t"], raw.arrays["states"], raw.arrays["outputs"]
    rec_u, rec_ref, rec_ctrl = raw.arrays["u"], raw.arrays["ref"], raw.arrays["ctrl"]
    progress = raw.ticker(progress)  # a long run also releases recorded pages on each tick

    out = np.empty(plant.N_OUTPUTS)
    scratch = np.empty(plant.N_OUTPUTS)  # the stages' outputs: the last is at the interval's end
    work = integrate.workspace(plant.N_STATES)  # work[0]: f(t, y) with the command held now
    method = integrate.METHODS[sim.method]
    u_box = [0.0]
    evals = 0
    steps = 0

    fast = _compiled.kernels(compiled)  # None: the pure-Python path
    evaluate = plant.evaluate if fast is None else fast.evaluate

    if fast is None:
        def rhs(t, yy, d, args):
            plant.evaluate(t, yy, u_box[0], P, hp, env, 0.0, 0.0, d, scratch)

        adaptive = integrate.adaptive_for(rhs)

        def step(t0, t1, yy, h, rtol, atol, method, work):
            return integrate.interval(rhs, t0, t1, yy, h, rtol, atol, _compiled.H_MIN,
                                      _compiled.MAX_STEPS, method, (), work, adaptive)
    else:
        def step(t0, t1, yy, h, rtol, atol, method, work):
            return fast.plant_step(t0, t1, yy, h, rtol, atol, u_box[0], P, hp, env, scratch,
                                   method, work)

    status, reason = "ok", None
    k = 0
    h = min(1e-4, times[1] - times[0]) if len(times) > 1 else 1e-4
    has_ref = False
    last_progress = wall0
    batch = None if fast is None else fast.batch(s, controller, model)
    interrupted_by = None
    try:  # an interrupt (Ctrl-C, or SIGTERM turned into one) ends the run as "incomplete"
        if batch is not None:  # the loop below, compiled with the controller law
            k, status, reason, evals, steps, has_ref, y = batch.run(
                model, y, h, atol, sim.rtol, method, times, is_out, is_ctl, rec_t, rec_states,
                rec_outputs, rec_u, rec_ref, rec_ctrl, progress, raw.release)
        # Per grid point: measure (the outputs at (t, y) that the interval before left in
        # ``scratch``; they do not depend on the command), sample the controller, evaluate
        # f(t, y) with the new command (the first stage of the next interval and the
        # recorded outputs), integrate the interval. The batch kernel does the same.
        fresh = False  # scratch holds the outputs at (t, y)
        lag = model.p("tau") > 0.0  # a spool lag: the spool is a state
        grid, ctl_at, out_at = ((times.tolist(), is_ctl.tolist(), is_out.tolist())  # fast indexing
                                if batch is None else ((), (), ()))
        last_i = len(grid) - 1
        for i, t in enumerate(grid if batch is None else ()):
            meas = None
            if ctl_at[i]:
                if not fresh:
                    evaluate(t, y, u_box[0], P, hp, env, 0.0, 0.0, work[0], scratch)
                    evals += 1
                meas = measurement(t, y, scratch)
                u_box[0] = float(controller.sample(sense(meas)))
                if not math.isfinite(u_box[0]):
                    status, reason = "failed", f"controller returned a non-finite command at t = {t:.6g} s"
                    break
                if not lag:
                    y[plant.SPOOL] = min(max(u_box[0], -1.0), 1.0)
            if fresh and not ctl_at[i]:  # same command: f(t, y) is the last stage's
                work[0] = work[integrate.FSAL]
                out[:] = scratch
            else:
                evaluate(t, y, u_box[0], P, hp, env, 0.0, 0.0, work[0], out)
                evals += 1
            if out_at[i]:
                rec_states[k] = y
                rec_outputs[k] = out
                rec_u[k] = u_box[0]
                ref = controller.force_reference
                has_ref = has_ref or math.isfinite(ref)
                rec_ref[k] = ref
                rec_ctrl[k] = controller.storage(meas if meas is not None else measurement(t, y, out))
                rec_t[k] = t  # last: a row counts once its time is written
                k += 1
            if i == last_i:
                break
            try:
                y, h, n_eval, n_step = hold_interval(step, t, grid[i + 1], y, h, sim.rtol,
                                                     atol, method, work)
            except IntegrationError as exc:
                status, reason = "failed", f"solver: {exc}; state {state_text(y)}"
                break
            except (ArithmeticError, ValueError) as exc:  # e.g. a math domain error in a trial step
                status, reason = "failed", (f"solver: {type(exc).__name__}: {exc} in the step from "
                                            f"t = {t:.6g} s; state {state_text(y)}")
                break
            fresh = True
            evals += n_eval
            steps += n_step
            bad = unphysical(y, P)
            if bad:
                status, reason = "failed", f"non-physical state at t = {times[i + 1]:.6g} s: {bad}; state {state_text(y)}"
                break
            if progress is not None and time.perf_counter() - last_progress > 0.5:
                progress(float(times[i + 1]))
                last_progress = time.perf_counter()
    except KeyboardInterrupt as exc:
        # rows are complete once their time is written (both loops write it last or at once)
        k = raw.recorded()
        if batch is not None:
            rec_ctrl[:k] = 0.0  # what batch.run fills in when it returns
            has_ref = bool(np.any(np.isfinite(rec_ref[:k])))
        if k:
            y = np.array(rec_states[k - 1])
        by = getattr(exc, "signal_name", "SIGINT")
        t_end = float(rec_t[k - 1]) if k else 0.0
        status, reason = "incomplete", (f"interrupted by {by} at t = {t_end:.6g} s of "
                                        f"{sim.duration:.6g} s; state {state_text(y)}")
        interrupted_by = by

    cols = raw.columns(k, (lambda t, states, outputs, u, ref, ctrl: columns(
        s, model, controller, t, states, outputs, u, ref, ctrl, fast=fast))
        if derive is None else derive(s, model, controller, fast))
    raw.close()
    solver = {"method": f"{sim.method} per hold interval" + ("" if fast is None else ", compiled")
              + ("" if batch is None else " with the controller law"), "rtol": sim.rtol, "rhs_evaluations": evals,
              "steps": steps, "wall_time": time.perf_counter() - wall0}
    if interrupted_by is not None:
        solver["interrupted_by"] = interrupted_by
    return Trajectory(scenario=s.name, controller=controller.name, columns=cols,
                      rho=controller.rho, status=status, reason=reason,
                      has_force_reference=has_ref,
                      has_position_reference=s.human.model == "impedance",
                      solver=solver, diagnostics=controller.diagnostics())


def measurement(t: float, y: np.ndarray, out: np.ndarray) -> Measurement:
    """What ideal sensors read at ``t`` s from the state ``y`` and the plant outputs ``out``.

    These outputs (``p``, ``Fh``, ``Fe``) do not depend on the valve command (the tests hold
    :func:`amplifier.plant.evaluate` to that), so any evaluation at ``(t, y)`` serves.
    Called at every control sample: the plant's index constants, not named views.
    """
    return Measurement(t=t, x=y[plant.X], v=y[plant.V], p=out[plant.O_P], T=y[plant.TEMP],
                       Fh=out[plant.O_FH], Fe=out[plant.O_FE])


def hold_interval(step, t0: float, t1: float, y: np.ndarray, h: float, rtol: float,
                  atol: np.ndarray, method: int, work: np.ndarray):
    """One hold interval by ``step`` (the path's integrator call, which updates ``y``).

    Returns ``(y(t1), next trial step s, evaluations, steps)``; raises
    :class:`amplifier.integrate.IntegrationError` when the integrator gives up.
    """
    h, n_eval, n_step, code, t_stop = step(t0, t1, y, h, rtol, atol, method, work)
    if code != integrate.OK:
        raise IntegrationError(failure_message(code, t_stop, _compiled.H_MIN, _compiled.MAX_STEPS))
    return y, h, n_eval, n_step


def unphysical(y: np.ndarray, P: np.ndarray) -> str:
    """Why state ``y`` is not physical ('' if it is): non-finite, ``m, T <= 0``, ``L0 + x <= 0``.

    Called after every hold interval: the plant's index constants, not named views."""
    vals = y.tolist()  # the common case, cheaply: a finite sum has no nan or inf in it
    if (math.isfinite(sum(vals)) and vals[plant.M] > 0.0 and vals[plant.TEMP] > 0.0
            and P[plant.P_L0] + vals[plant.X] > 0.0):
        return ""
    if not np.all(np.isfinite(y)):
        return "non-finite state"
    if y[plant.M] <= 0.0:
        return "chamber mass <= 0"
    if y[plant.TEMP] <= 0.0:
        return "temperature <= 0 K"
    if P[plant.P_L0] + y[plant.X] <= 0.0:
        return "chamber volume <= 0 (piston through the dead volume)"
    return ""


def state_text(y: np.ndarray) -> str:
    """The physical states as ``x=... m, v=... m/s, m=... kg, T=... K``."""
    n = plant.STATES.view(y)
    return f"x={n.x:.6g} m, v={n.v:.6g} m/s, m={n.m:.6g} kg, T={n.T:.6g} K"


def columns(s, model: plant.PlantModel, controller: Controller, t, states, outputs, u, ref,
            ctrl, fast=None) -> dict[str, np.ndarray]:
    """Time-series columns of :data:`amplifier.trajectory.COLUMNS` (but ``S``, ``margin``)."""
    p = model.named
    st, o = plant.STATES.view(states), plant.OUTPUTS.view(outputs)
    # contiguous copies: the storage functions run several times faster on them than on
    # the strided columns of the record
    x, v, m, T = (np.ascontiguousarray(c) for c in (st.x, st.v, st.m, st.T))
    kw = dict(R=p.R, F0=p.patm * p.Ap, L0=p.L0)
    Fa = o.Fa
    if s.human.model == "impedance":
        x_ref = (np.array([profiles.evaluate(model.human_profile, ti)[0] for ti in t])
                 if fast is None else fast.profile_series(model.human_profile, t))
    else:
        x_ref = x.copy()
    ML = p.Mp + controller.virtual_mass
    return {
        "t": t, "x": x, "v": v, "p": o.p, "T": T, "m": m, "u": u, "spool": o.spool,
        "mdot_in": o.mdot_in, "mdot_out": o.mdot_out, "Q": o.Q, "Fh": o.Fh, "Fe": o.Fe,
        "Fa": Fa, "Fa_ref": np.where(np.isfinite(ref), ref, Fa), "Ff": o.Ff,
        "x_ref": x_ref, "s": o.s, "supplied": st.supplied,
        "W_ex": storage.exergy(m, T, x, gamma=p.gamma, T0=p.T0, **kw),
        "W_adb": storage.adiabatic(m, T, x, gamma=p.gamma, **kw),
        "W_iso": storage.isothermal(m, T, x, **kw),
        "S_kinetic": 0.5 * ML * v * v, "S_controller": ctrl,
        "mech": st.mech, "flow": st.flow, "heat": st.heat, "air_in": st.air_in,
        "friction": st.friction,
    }


# ``amplifier.simulate(...)`` is the Python API's function (docs/reference.md): this module,
# which Python binds to that name on import, is made callable as it.
from amplifier import api as _api  # noqa: E402

_api.make_callable(__name__, _api.simulate)

"""One simulation: plant + controller + human + environment -> :class:`Trajectory`.

This module prepares a run (the controller, the sensor model, the plant model, the grid of
sample times, the record) and hands it to the one integrator loop, the kernel
:func:`amplifier.loop._batch` driven by :class:`amplifier.compiled.Batch` (compiled by
numba for the controller's law, or the same source interpreted: ``AMPLIFIER_COMPILED=0``
or numba missing). There the controller is sampled with sample-and-hold at
``simulation.control_rate`` through the scenario's sensor model
(:class:`amplifier.sensors.SensorModel`), as its flat law inside the loop
(:mod:`amplifier.controllers.protocol`) or, for a controller without one, in Python at
each control sample (the kernel returns to :class:`~amplifier.compiled.Batch`, which calls
the controller), and the plant is integrated one hold interval at a time by
:func:`amplifier.integrate.interval` (one RK4 step checked by its embedded estimate, or
adaptive Dormand-Prince: ``simulation.method``), so every step ends on a control or output
sample (docs/physics.md §9).

``control_rate: null`` is continuous control: a law that is a function of time alone
(``CONTINUOUS``: ``closed``, ``open_loop``) is evaluated inside the right-hand side and the integrator
steps freely between output samples; any other controller (a law with a state of its own,
a Python controller) is sampled every :data:`CONTINUOUS_PERIOD` s, continuous for the
plant's bandwidth. The exergy books and the supply-rate integral are quadrature states of
the plant (:mod:`amplifier.plant`), integrated with the same steps.
"""

from __future__ import annotations

import math
import time

import numpy as np

from amplifier import (assemble, envelope, integrate, plant, profiles, provenance, recording,
                       scenario)
from amplifier import compiled as _compiled
from amplifier.loop import state_text, unphysical  # noqa: F401 (re-exported)
from amplifier.physics import joint_storage, storage
from amplifier.sensors import SensorModel, measurement  # noqa: F401 (re-exported)
from amplifier.trajectory import Trajectory
from amplifier.controllers import registry
from amplifier.controllers.base import Controller

CONTINUOUS_PERIOD = 1.0e-4
"""Hold interval s used when ``simulation.control_rate`` is null."""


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
    """Absolute tolerance per state, ``rtol`` times the state's natural scale (SI units).

    As many entries as ``y0`` has: a single-acting run integrates only the first
    :data:`amplifier.plant.N_STATES_SINGLE` states."""
    p = model.named
    A1, stroke, L0 = p.A1, p.stroke, p.L0
    m_ref = p.ps * A1 * (L0 + stroke) / (p.R * p.T0)
    e_ref = p.ps * A1 * stroke
    scale = np.full(plant.N_STATES, e_ref)  # the energies (J) of the books, and by row:
    named = plant.STATES.view(scale)
    named.x, named.v, named.m, named.T, named.a, named.air_in = stroke, 1.0, m_ref, p.T0, 1.0, m_ref
    m2_ref = p.ps * p.A2 * (p.L2 + stroke) / (p.R * p.T0)  # the rod side (§10)
    named.m2, named.T2, named.a2 = m2_ref if m2_ref > 0.0 else m_ref, p.T0, 1.0
    return rtol * scale[:len(y0)]


def simulate(s, controller: Controller | None = None, progress=None, *,
             compiled: bool | None = None, derive=None,
             keep_interrupted: bool = False) -> Trajectory:
    """Simulate scenario ``s`` (a validated :class:`amplifier.scenario.Scenario`).

    ``controller`` defaults to the scenario's. ``progress``, if given, is called with the
    simulated time s now and then. A solver failure or a non-physical state ends the run
    with ``status = "failed"`` and what was simulated up to then. An interrupt (Ctrl-C, or
    SIGTERM turned into one) frees the recording and propagates, so that no caller takes
    the part simulated for a result; with ``keep_interrupted`` (``hpa run``, which writes
    it as an incomplete run folder) it ends the run with ``"incomplete"`` and the rows
    complete up to then instead.
    ``compiled``: use the numba kernels of :mod:`amplifier.compiled` (None: when numba is
    installed; False: never, the same loop interpreted).
    ``derive``: instead of :func:`columns`, ``derive(s, model, controller, fast)`` makes the
    function of the raw record's fields (``t, states, outputs, u, ref, ctrl``) whose mapping
    becomes the trajectory's columns, called once, or block by block for a long run (a
    sweep's compiled summary, :mod:`amplifier.summary`, returns none).
    Raises :class:`amplifier.scenario.ScenarioError` for a scenario copied around validation
    (``model_copy(update=...)``) into one that is not valid (:func:`amplifier.scenario.validated`).
    """
    s = scenario.validated(s)
    sim = s.simulation
    period = 0.0 if sim.control_rate is None else 1.0 / sim.control_rate
    if controller is None:  # before the compile: a controller refused at build waits for none
        probe = assemble.plant_model(s)
        controller = registry.build(s.controller, assemble.plant_info(probe, period), s.base_dir)
    fast = _compiled.prepared(compiled)  # now, so that wall_time is the simulation alone
    wall0 = time.perf_counter()
    controller.reset()
    model = assemble.plant_model(s, rho=controller.rho)
    sense = SensorModel(getattr(s, "sensors", None), period or CONTINUOUS_PERIOD,
                        rod=model.p("actuator") != 0.0)
    y = assemble.initial_state(s, model)
    atol = tolerances(model, y, sim.rtol)
    batch = _compiled.batch_for(fast, s, controller, model, None if sense.ideal else sense)
    if batch.continuous:  # the law in the right-hand side: the grid is the output samples
        times, is_out, is_ctl = sample_times(sim.duration, sim.output_rate, sim.output_rate)
        is_ctl[1:] = False
    else:
        times, is_out, is_ctl = sample_times(sim.duration, sim.output_rate, sim.control_rate)
    if fast is not None:  # this law's loop compiled (or loaded) now, not counted as its run
        batch.prepare(model, y, times[:1], is_ctl[:1])

    # the samples: arrays, or memory-mapped temporary files for long runs (bounded memory)
    raw = recording.RawRecord(int(np.count_nonzero(is_out)),
                              {"t": 1, "states": len(y), "outputs": plant.N_OUTPUTS,
                               "u": 1, "ref": 1, "ctrl": 1})
    rec = [raw.arrays[name] for name in ("t", "states", "outputs", "u", "ref", "ctrl")]
    h = min(1e-4, times[1] - times[0]) if len(times) > 1 else 1e-4
    interrupted_by = None
    try:
        k, status, reason, evals, steps, has_ref, y = batch.run(
            model, y, h, atol, sim.rtol, integrate.METHODS[sim.method], times, is_out, is_ctl,
            *rec, raw.ticker(progress), raw.release if raw.spilled else None)
    except KeyboardInterrupt as exc:  # rows are complete once their time is written
        if not keep_interrupted:
            raw.close()
            raise
        k = raw.recorded()
        batch.store(k, *rec[:3], rec[5])
        has_ref = bool(np.any(np.isfinite(rec[4][:k])))
        if k:
            y = np.array(rec[1][k - 1])
        interrupted_by = getattr(exc, "signal_name", "SIGINT")
        t_end = float(rec[0][k - 1]) if k else 0.0
        status, reason = "incomplete", (f"interrupted by {interrupted_by} at t = {t_end:.6g} s "
                                        f"of {sim.duration:.6g} s; state {state_text(y)}")
        evals, steps = batch.counts()
    cols = raw.columns(k, (lambda t, states, outputs, u, ref, ctrl: columns(
        s, model, controller, t, states, outputs, u, ref, ctrl, fast=fast))
        if derive is None else derive(s, model, controller, fast))
    raw.close()
    solver = {"method": _method_text(sim.method, fast is not None, batch), "rtol": sim.rtol,
              "rhs_evaluations": evals, "steps": steps,
              "wall_time": time.perf_counter() - wall0 - batch.compile_seconds}
    if interrupted_by is not None:
        solver["interrupted_by"] = interrupted_by
    return Trajectory(scenario=s.name, controller=controller.name, columns=cols,
                      rho=controller.rho, status=status, reason=reason,
                      has_force_reference=has_ref,
                      has_position_reference=s.human.model == "impedance",
                      solver=solver, diagnostics=controller.diagnostics(),
                      source=provenance.source(s),
                      envelope=_envelope(s, controller))


def _envelope(s, controller) -> dict | None:
    """Whether the run of ``s`` stays inside the envelope ``controller``'s config declares
    (:func:`amplifier.envelope.check`; None without a config or an envelope)."""
    config = getattr(controller, "config", None)
    return None if config is None else envelope.check(s, config)


def _method_text(method: str, fast: bool, batch) -> str:
    """The report's ``solver.method``: the method, how the command enters, which path."""
    if batch.continuous:
        text = f"{method} between output samples, the command in the right-hand side"
    else:
        text = f"{method} per hold interval"
    if fast:
        text += ", compiled"
        if not batch.python:
            text += " with the controller law"
    elif not batch.python:
        text += ", the controller law interpreted"
    return text


def columns(s, model: plant.PlantModel, controller: Controller, t, states, outputs, u, ref,
            ctrl, fast=None) -> dict[str, np.ndarray]:
    """Time-series columns of :data:`amplifier.trajectory.COLUMNS` (but ``S``, ``margin``)."""
    p = model.named
    double = p.actuator != 0.0
    if states.shape[1] < plant.N_STATES:  # a single-acting record: the rod-side rows unused
        states = np.pad(states, ((0, 0), (0, plant.N_STATES - states.shape[1])))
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
    if double:  # the joint storages and the rod side's columns (docs/physics.md §10)
        m2, T2 = np.ascontiguousarray(st.m2), np.ascontiguousarray(st.T2)
        geo = dict(R=p.R, patm=p.patm, Ar=p.A1 - p.A2, L1=p.L0, L2=p.L2, stroke=p.stroke)
        storages = {
            "W_ex": joint_storage.exergy(m, T, m2, T2, x, gamma=p.gamma, T0=p.T0, **geo),
            "W_adb": joint_storage.adiabatic(m, T, m2, T2, x, gamma=p.gamma, **geo),
            "W_iso": joint_storage.isothermal(m, T, m2, T2, x, **geo)}
        rod = {"p2": o.p2, "T2": T2, "m2": m2, "mdot_in2": o.mdot_in2,
               "mdot_out2": o.mdot_out2, "Q2": o.Q2,
               "mech2": st.mech2, "flow2": st.flow2, "heat2": st.heat2}
        if p.valve_config == 2.0:
            rod["u2"] = o.u2
        rod["W_ex_cap"], rod["W_ex_rod"] = joint_storage.exergy_parts(
            m, T, m2, T2, x, gamma=p.gamma, T0=p.T0, **geo)
    else:
        storages = {"W_ex": storage.exergy(m, T, x, gamma=p.gamma, T0=p.T0, **kw),
                    "W_adb": storage.adiabatic(m, T, x, gamma=p.gamma, **kw),
                    "W_iso": storage.isothermal(m, T, x, **kw)}
        rod = {}
    return {
        "t": t, "x": x, "v": v, "p": o.p, "T": T, "m": m, "u": u, "spool": o.spool,
        "mdot_in": o.mdot_in, "mdot_out": o.mdot_out, "Q": o.Q, "Fh": o.Fh, "Fe": o.Fe,
        "Fa": Fa, "Fa_ref": np.where(np.isfinite(ref), ref, Fa), "Ff": o.Ff, "Fstop": o.Fstop,
        "x_ref": x_ref, "s": o.s, "supplied": st.supplied,
        **storages,
        "S_kinetic": 0.5 * ML * v * v, "S_controller": ctrl,
        "mech": st.mech, "flow": st.flow, "heat": st.heat, "air_in": st.air_in,
        "friction": st.friction, "human_work": st.human_work, "stop_work": st.stop_work, **rod,
    }


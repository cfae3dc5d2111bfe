"""Benchmarks of the simulator on one scenario, as ratios against baselines of the same run.

    python benchmarks/bench.py [--scenario scenarios/paper-sinusoid.yaml] [--b2-duration 2]
                               [--repeat 3] [--sweep 16] [--sweep-duration S] [--dask N]
                               [--continuous benchmarks/valve-spring.yaml]
                               [--json results.json] [--quick] [--only-continuous]
                               [--sweep-targets] [--actuators-only]
                               [--actuator-duration S] [--actuator-sweep N]
                               [--law-replay] [--replay-duration S]

Rows (all on the scenario as given: 10 s simulated, control and output at 1 kHz):

- B1: the project's right-hand side (:func:`amplifier.plant.evaluate`, plain Python)
  integrated by ``scipy.integrate.solve_ivp`` (LSODA, rtol 1e-6, atol 1e-6 times each
  state's scale), one call per control period, the Python controller sampled between;
- B2: the plant as :func:`amplifier.plant.to_nlsys`, interconnected with the human
  (an ``nlsys`` of the impedance law), one ``control.input_output_response`` (LSODA, the
  same tolerances) per control period; run over ``--b2-duration`` s and extrapolated
  linearly to the full duration (it is per-period work, so the rate is steady);
- B1 tightened (LSODA at rtol 1e-9), a diagnostic: B1 at rtol 1e-6 is itself about 1e-3
  off a converged solution, so matching it to 1e-4 says nothing; the tightened B1 is
  what the 1e-4 match is checked against as well;
- the project's pure-Python path (``simulate(compiled=False)``);
- compiled, the controller in Python (the loop returns to Python at each control sample);
- compiled with the controller law (``force_scaling`` in compiled code, the whole loop
  in a few compiled calls), with the default ``simulation.method: rk4`` and with
  ``dopri5`` (the adaptive pair on every interval) for comparison;
- the compiled path's first call in a fresh process: with an empty disk cache (compile
  included) and with the cache filled (load included);
- ``hpa run`` wall time in a fresh process (with and without the figures);
- sweep rate: ``hpa sweep`` variants per second on all cores; with ``--dask N``, the same
  sweep on a Dask ``LocalCluster`` of N workers against a local pool of N processes;
- both actuators (:func:`actuator_timings`; ``--actuators-only`` prints only it): every
  bundled controller's loop CPU time per control sample on the single chamber, a 5/3
  valve and two 3-way valves, against ``force_scaling`` on the same actuator and on the
  single chamber; a copy of ``force_scaling`` from outside the package and the example
  plug-in (``examples/admittance``) against the bundled law; a sweep's variant against one
  judged run on each actuator;
- the laws alone (:func:`law_replay_timings`; ``--law-replay`` prints only it): every
  bundled controller's compiled law and storage, without the plant, per control sample,
  replayed on the measurements it took in one run of each actuator's task (least of 80
  replays in one compiled loop): the figure the loop's ratios above sit on, less exposed
  to a shared machine's drift, since one replay lasts milliseconds;
- controller timing (:func:`controller_timings`; ``--timings-only`` prints only it): every
  bundled controller's simulation time and sweep time (``--timing-sweep`` variants) on the
  paper task and on a 20 s lift (``hot-supply``), as ratios against ``force_scaling``'s.
- continuous control (``--continuous``, default ``benchmarks/valve-spring.yaml``: 30 s of
  an open-loop sine valve command against a spring, ``control_rate: null``, the command in
  the right-hand side): the project against the same plant in plain Python under one
  ``solve_ivp`` call (LSODA at the scenario's rtol, the open-loop command evaluated in the
  right-hand side, ``t_eval`` at the output samples), as a ratio measured in this run
  (:func:`continuous_row`; ``--only-continuous`` runs that row alone).

``--sweep-targets`` runs only the sweep speed targets of issue 12 (:func:`sweep_targets`):
the floor (:func:`floor_rk4`, a bare compiled RK4 loop over the same right-hand side, five
evaluations per control interval) against the project's compiled kernel, in wall and CPU
seconds; a sweep variant's cost against its kernel time (:func:`variant_cost`); 10,000
variants of the paper task by ``hpa sweep --jobs 2`` (:func:`hpa_sweep_wall`, with the load
average and the CPU seconds); Dask on a ``LocalCluster`` of 2 workers against the local pool.

For each simulation row: the wall time (best of ``--repeat`` where cheap), the speed-up
against B1 and B2, the exergy residual of docs/physics.md §8 and the largest relative
difference from B1 over the samples of ``x, v, p, T, m`` (each channel's largest
deviation divided by its largest magnitude).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

CHANNELS = ("x", "v", "p", "T", "m")


# ------------------------------------------------------------------ baselines


def _controller(s):
    from amplifier import assemble
    from amplifier.controllers import registry

    period = 1.0 / s.simulation.control_rate
    ctl = registry.build(s.controller, assemble.plant_info(assemble.plant_model(s), period),
                         s.base_dir)
    ctl.reset()
    return ctl


def _measurement(t, y, u, P, hp, env, dy, out):
    from amplifier import plant, simulation

    plant.evaluate(t, y, plant.inputs(u), P, hp, env, dy, out)
    return simulation.measurement(t, y, out)


def baseline_b1(s, duration: float, rtol: float = 1e-6, atol_factor: float = 1.0) -> dict:
    """solve_ivp (LSODA, rtol 1e-6) of the plain-Python RHS, one call per control period.

    ``rtol`` and ``atol_factor`` (times the absolute tolerance at rtol 1e-6) tighten it for
    the converged reference.
    """
    from scipy.integrate import solve_ivp

    from amplifier import assemble, plant, simulation

    ctl = _controller(s)
    model = assemble.plant_model(s, rho=ctl.rho)
    P, hp, env = model.params, model.human_profile, model.environment
    y = assemble.initial_state(s, model)
    atol = simulation.tolerances(model, y, 1e-6) * atol_factor
    times, is_out, is_ctl = simulation.sample_times(duration, s.simulation.output_rate,
                                                  s.simulation.control_rate)
    dy, out, scratch = np.empty(len(y)), np.empty(plant.N_OUTPUTS), np.empty(plant.N_OUTPUTS)
    u = [0.0]
    rec = []

    def f(t, yy):
        d = np.empty(len(yy))
        plant.evaluate(t, yy, plant.inputs(u[0]), P, hp, env, d, scratch)
        return d

    lag = model.p("tau") > 0.0  # s: a spool lag makes the spool a state
    wall0 = time.perf_counter()
    evals = 0
    for i, t in enumerate(times):
        if is_ctl[i]:
            u[0] = float(ctl.sample(_measurement(t, y, u[0], P, hp, env, dy, out)))
            if not lag:
                y[plant.SPOOL] = min(max(u[0], -1.0), 1.0)
        if is_out[i]:
            plant.evaluate(t, y, plant.inputs(u[0]), P, hp, env, dy, out)
            rec.append((t, y[plant.X], y[plant.V], out[plant.O_P], y[plant.TEMP], y[plant.M]))
        if i + 1 == len(times):
            break
        sol = solve_ivp(f, (t, times[i + 1]), y, method="LSODA", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"B1: solve_ivp failed at t = {t}: {sol.message}")
        evals += sol.nfev
        y = sol.y[:, -1].copy()
    wall = time.perf_counter() - wall0
    return {"wall": wall, "samples": np.array(rec), "rhs_evaluations": evals}


def baseline_continuous(s, rtol: float | None = None) -> dict:
    """One ``solve_ivp`` (LSODA) of a continuous open-loop scenario in plain Python.

    The right-hand side is :func:`amplifier.plant.evaluate` with the open-loop command
    clamped to -1..1 evaluated at each call; ``atol`` is ``rtol`` times each state's scale
    (:func:`amplifier.simulation.tolerances`); the solution at the output samples.
    """
    from scipy.integrate import solve_ivp

    from amplifier import assemble, plant, profiles, simulation
    from amplifier.controllers import registry

    rtol = s.simulation.rtol if rtol is None else rtol
    model = assemble.plant_model(s)
    ctl = registry.build(s.controller, assemble.plant_info(model, simulation.CONTINUOUS_PERIOD),
                         s.base_dir)
    if ctl.name != "open_loop":
        raise RuntimeError("the continuous baseline is written for an open-loop command")
    P, hp, env = model.params, model.human_profile, model.environment
    y0 = assemble.initial_state(s, model)
    scratch = np.empty(plant.N_OUTPUTS)
    code = ctl._code

    def f(t, y):
        dy = np.empty(len(y))
        u = min(max(profiles.evaluate(code, t)[0], -1.0), 1.0)
        plant.evaluate(t, y, plant.inputs(u), P, hp, env, dy, scratch)
        return dy

    D = s.simulation.duration
    t_out = simulation.sample_times(D, s.simulation.output_rate, s.simulation.output_rate)[0]
    wall0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, D), y0, method="LSODA", rtol=rtol,
                    atol=simulation.tolerances(model, y0, rtol), t_eval=t_out)
    wall = time.perf_counter() - wall0
    if not sol.success:
        raise RuntimeError(f"continuous baseline: solve_ivp failed: {sol.message}")
    rows = [sol.t, sol.y[plant.X], sol.y[plant.V], sol.y[plant.M], sol.y[plant.TEMP]]
    return {"wall": wall, "samples": np.column_stack(rows), "rhs_evaluations": int(sol.nfev)}


def continuous_row(path: str, repeat: int) -> dict:
    """The continuous-control measurement: the project (best of ``repeat``, all of
    :func:`amplifier.simulation.simulate`) against :func:`baseline_continuous` (best of 2) in
    this process; their ratio, counts, the largest relative difference of ``x, v, m, T``
    and the exergy residual."""
    from amplifier import compiled, passivity, scenario, simulation

    compiled.warmup()
    s = scenario.load(path)
    simulation.simulate(s)
    t_proj, tr = best_of(lambda: simulation.simulate(s), repeat)
    t_lsoda, base = best_of(lambda: baseline_continuous(s), 2)
    s_held = scenario.load(path, [f"simulation.control_rate={1 / simulation.CONTINUOUS_PERIOD}"])
    t_held, tr_held = best_of(lambda: simulation.simulate(s_held), max(1, repeat // 4))
    mine = np.column_stack([tr[c] for c in ("t", "x", "v", "m", "T")])
    ref = base["samples"]
    diff = max(float(np.max(np.abs(mine[:, j] - ref[:, j])) / np.max(np.abs(ref[:, j])))
               for j in range(1, ref.shape[1]))
    res = passivity.judge(tr, s.monitor.storage, s.monitor.tolerance).energy_balance[
        "exergy_residual"]
    return {"scenario": s.name, "duration": s.simulation.duration, "project": t_proj,
            "lsoda": t_lsoda, "ratio": t_lsoda / t_proj, "method": tr.solver["method"],
            "evaluations": tr.solver["rhs_evaluations"], "steps": tr.solver["steps"],
            "lsoda_evaluations": base["rhs_evaluations"], "diff": diff, "residual": res,
            "held": t_held, "held_evaluations": tr_held.solver["rhs_evaluations"]}


def print_continuous(c: dict) -> None:
    ok = "yes" if c["ratio"] >= 20 else "NO"
    print(f"continuous control ({c['scenario']}, {c['duration']:g} s, {c['method']}): "
          f"project {c['project'] * 1e3:.1f} ms ({c['evaluations']} evaluations, {c['steps']} "
          f"steps), plain-Python LSODA {c['lsoda'] * 1e3:.0f} ms ({c['lsoda_evaluations']} "
          f"evaluations): {c['ratio']:.0f}x (target >= 20x: {ok}); rel diff {c['diff']:.1e}, "
          f"exergy residual {c['residual']:.1e}; held every 0.1 ms instead: "
          f"{c['held'] * 1e3:.0f} ms ({c['held_evaluations']} evaluations, "
          f"{c['lsoda'] / c['held']:.1f}x LSODA)")


def baseline_b2(s, duration: float) -> dict:
    """python-control: to_nlsys + a human nlsys, input_output_response per control period."""
    import control

    from amplifier import assemble, plant, profiles, simulation

    ctl = _controller(s)
    model = assemble.plant_model(s, rho=ctl.rho)
    P, hp, env = model.params, model.human_profile, model.environment
    if s.human.model != "impedance":
        raise RuntimeError("B2 is written for an impedance human")
    K, B = s.human.stiffness, s.human.damping

    def human_out(t, x, u, params):
        xd, vd = profiles.evaluate(hp, t)
        return np.array([K * (xd - u[0]) + B * (vd - u[1])])

    hum = control.nlsys(None, human_out, inputs=["x", "v"], outputs=["Fh"], name="human")
    sysp = plant.to_nlsys(model)
    loop = control.interconnect([sysp, hum], inputs=["u", "Fe"],
                                outputs=["x", "v", "p", "T", "Fa"], name="closed_loop")
    lag = model.p("tau") > 0.0  # s: a spool lag makes the spool a state
    idx = [plant.X, plant.V, plant.M, plant.TEMP] + ([plant.SPOOL] if lag else [])
    y = assemble.initial_state(s, model)
    atol = simulation.tolerances(model, y, 1e-6)[idx]
    xs = y[idx].copy()
    times, is_out, is_ctl = simulation.sample_times(duration, s.simulation.output_rate,
                                                  s.simulation.control_rate)
    dy, out = np.empty(len(y)), np.empty(plant.N_OUTPUTS)
    u = 0.0
    rec = []
    full = np.zeros(len(y))
    wall0 = time.perf_counter()
    for i, t in enumerate(times):
        full[idx] = xs
        if not lag:
            full[plant.SPOOL] = min(max(u, -1.0), 1.0)
        if is_ctl[i]:
            u = float(ctl.sample(_measurement(t, full, u, P, hp, env, dy, out)))
            if not lag:
                full[plant.SPOOL] = min(max(u, -1.0), 1.0)
        if is_out[i]:
            plant.evaluate(t, full, plant.inputs(u), P, hp, env, dy, out)
            rec.append((t, full[plant.X], full[plant.V], out[plant.O_P], full[plant.TEMP],
                        full[plant.M]))
        if i + 1 == len(times):
            break
        resp = control.input_output_response(
            loop, T=[t, times[i + 1]], U=np.array([[u, u], [0.0, 0.0]]), X0=xs,
            solve_ivp_method="LSODA", solve_ivp_kwargs={"rtol": 1e-6, "atol": atol})
        xs = np.asarray(resp.states)[:, -1].copy()
    wall = time.perf_counter() - wall0
    return {"wall": wall, "samples": np.array(rec)}


# ------------------------------------------------------------------ the project's paths


def samples_of(traj) -> np.ndarray:
    return np.column_stack([traj["t"]] + [traj[c] for c in CHANNELS])


def max_rel_diff(a: np.ndarray, b: np.ndarray) -> tuple[float, str]:
    """Largest per-channel ``max|a - b| / max|b|`` over the common samples, and its channel."""
    n = min(len(a), len(b))
    assert np.allclose(a[:n, 0], b[:n, 0]), "sample times differ"
    worst, which = 0.0, ""
    for j, name in enumerate(CHANNELS, start=1):
        d = float(np.max(np.abs(a[:n, j] - b[:n, j])) / max(np.max(np.abs(b[:n, j])), 1e-300))
        if d > worst:
            worst, which = d, name
    return worst, which


def run_project(s, mode: str):
    """Simulate ``s`` on one path: ``pure``, ``interval`` or ``batch``; the trajectory.

    A row's wall time is that of this whole call: all of :func:`amplifier.simulation.simulate`
    (set-up, the loop, the output columns).
    """
    from amplifier import compiled, simulation

    old = os.environ.get(compiled.ENV_SWITCH)
    try:
        if mode == "interval":
            os.environ[compiled.ENV_SWITCH] = "interval"
        elif mode == "batch":
            os.environ.pop(compiled.ENV_SWITCH, None)
        return simulation.simulate(s, compiled=(mode != "pure"))
    finally:
        if old is None:
            os.environ.pop(compiled.ENV_SWITCH, None)
        else:
            os.environ[compiled.ENV_SWITCH] = old


def best_of(fn, repeat: int):
    """The least wall time of ``repeat`` calls and the last result (a shared machine's
    noise only ever adds time, so the minimum is the estimate of the cost)."""
    best, result = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def child(scenario_path: str) -> None:
    """In a fresh process: the first compiled simulation (compile or cache load), then warm."""
    t0 = time.perf_counter()
    from amplifier import compiled, scenario, simulation

    s = scenario.load(scenario_path)
    t1 = time.perf_counter()
    tr = simulation.simulate(s, compiled=True)
    t2 = time.perf_counter()
    tr2 = simulation.simulate(s, compiled=True)
    t3 = time.perf_counter()
    warm_load = compiled.warmup()  # all signatures are there now: ~0
    print(json.dumps({"imports": t1 - t0, "first": t2 - t1, "warm": t3 - t2,
                      "status": tr.status, "same": bool(np.array_equal(tr["x"], tr2["x"])),
                      "after": warm_load}))


def fresh_process(scenario_path: str, cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("AMPLIFIER_COMPILED", None)
    out = subprocess.run([sys.executable, __file__, "--child", scenario_path], env=env,
                         capture_output=True, text=True, check=True, cwd=str(ROOT))
    return json.loads(out.stdout.strip().splitlines()[-1])


def hpa_run(scenario_path: str, plots: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "amplifier", "run", scenario_path, "--out",
               str(Path(tmp) / "run")] + ([] if plots else ["--no-plots"])
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=str(ROOT))
        wall = time.perf_counter() - t0
        if proc.returncode > 1:
            raise RuntimeError(f"hpa run failed ({proc.returncode}): {proc.stderr.strip()}")
        return wall


def sweep_rate(scenario_path: str, n: int, duration: float | None = None,
               executor: str = "local", scheduler: str | None = None, jobs: int = 0,
               overrides=(), vary=None) -> dict:
    """Variants per second of ``hpa sweep`` over ``n`` variants (the carried mass from 5 to
    15 kg, ``duration`` s each, default the scenario's), the workers' start and warm-up
    included: on a local pool of ``jobs`` processes (0: all cores) or on the Dask scheduler
    at ``scheduler``."""
    from amplifier import sweeps as sweep

    ctx, axes = sweep.prepare(scenario_path, [f"environment.0.mass=5:15:lin:{n}"]
                              if vary is None else list(vary), list(overrides), duration)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = sweep.run_sweep(ctx, axes, Path(tmp) / "sw", progress=False, report=False,
                              executor=executor, scheduler=scheduler, jobs=jobs,
                              samples=None if vary is None else n)
        wall = time.perf_counter() - t0
        assert res.computed == n and res.counts["ok"] == n, res.counts
    return {"n": n, "wall": wall, "rate": n / wall, "executor": executor,
            "jobs": jobs or os.cpu_count()}


TIMED_CONTROLLERS = {
    "force_scaling": "{type: force_scaling, rho: 4.0}",
    "pi_force": "{type: pi_force, rho: 4.0}",
    "passive_force_scaling": "{type: passive_force_scaling, rho: 4.0}",
    "energy_tank": "{type: energy_tank, inner: {type: force_scaling, rho: 4.0}}",
    "passivity_observer": "{type: passivity_observer, inner: {type: force_scaling, rho: 4.0}}",
}
"""The controllers of :func:`controller_timings` (the scenario's ``controller`` replaced)."""


def controller_timings(tasks, repeat: int = 7, sweep_n: int = 0,
                       sweep_duration: float | None = None, sweep_repeat: int = 2,
                       controllers=TIMED_CONTROLLERS) -> list[dict]:
    """Simulation time of every bundled controller against ``force_scaling``'s on the same
    tasks, in one run (docs/reference.md: ``solver.wall_time``).

    ``tasks`` are ``(scenario path or name, duration s)``. Per task and controller: the
    least ``solver.wall_time`` (report.json: the loop and the columns) of ``repeat``
    compiled simulations and, with ``sweep_n > 0``, the least wall time of ``sweep_repeat``
    :func:`sweep_rate` sweeps of ``sweep_n`` variants of ``sweep_duration`` s (default
    ``None``: the task's own duration, what a sweep of that task runs; a short duration
    weighs the start, where the passive laws' empty tanks throttle most), the pool's start
    included. The repetitions go round the controllers (a shared machine's load
    then falls on all of them alike). Rows carry the ratios against ``force_scaling``'s row
    of the same task.
    """
    from amplifier import compiled, scenario, simulation

    compiled.warmup()
    rows = []
    for path, duration in tasks:
        runs = {name: scenario.load(path, [f"controller={spec}",
                                           f"simulation.duration={duration}"])
                for name, spec in controllers.items()}
        walls = {name: math.inf for name in controllers}
        sweeps = {name: math.inf for name in controllers}
        methods = {name: simulation.simulate(s).solver["method"] for name, s in runs.items()}
        for _ in range(repeat):
            for name, s in runs.items():
                walls[name] = min(walls[name], simulation.simulate(s).solver["wall_time"])
        for _ in range(sweep_repeat if sweep_n else 0):
            for name, spec in controllers.items():
                sweeps[name] = min(sweeps[name], sweep_rate(
                    path, sweep_n, duration if sweep_duration is None else sweep_duration,
                    overrides=[f"controller={spec}"])["wall"])
        first = next(iter(controllers))
        for name, s in runs.items():
            row = {"task": f"{s.name} {duration:g} s", "controller": name, "wall": walls[name],
                   "ratio": walls[name] / walls[first], "method": methods[name]}
            if sweep_n:
                row["sweep_wall"] = sweeps[name]
                row["sweep_ratio"] = sweeps[name] / sweeps[first]
            rows.append(row)
    return rows


ACTUATORS = {
    "single": ("paper-sinusoid", []),
    "five_three": ("push-pull", []),
    "dual_three_way": ("push-pull", ["valve.configuration=dual_three_way"]),
}
"""The actuators of :func:`actuator_timings`: the paper task (one chamber) and the
double-acting push-pull task (docs/physics.md §10) with a 5/3 valve and with two 3-way
valves, each controlled and recorded at 1 kHz."""
ACTUATOR_CONTROLLERS = {
    "force_scaling": {"type": "force_scaling", "rho": 4.0},
    "pi_force": {"type": "pi_force", "rho": 4.0},
    "passive_force_scaling": {"type": "passive_force_scaling", "rho": 4.0},
    "energy_tank": {"type": "energy_tank", "inner": {"type": "force_scaling", "rho": 4.0}},
    "passivity_observer": {"type": "passivity_observer",
                           "inner": {"type": "force_scaling", "rho": 4.0}},
    "open_loop": {"type": "open_loop", "command": {"type": "sine", "amplitude": 0.3,
                                                   "frequency": 1.0}},
    "closed": {"type": "closed"},
}
"""Every bundled controller, as :func:`actuator_timings` runs it."""
PLUGIN = "bench_plugin_force_scaling"
"""The module name of :func:`plugin_force_scaling`'s copy."""


def plugin_force_scaling():
    """A controller from outside the bundled set with the arithmetic of ``force_scaling``:
    the module's source loaded again as a module of its own (:data:`PLUGIN`, outside the
    package), whose class declares its own copy of the law. Returns the class."""
    import importlib.util

    from amplifier.controllers import force_scaling

    mod = sys.modules.get(PLUGIN)
    if mod is None:
        spec = importlib.util.spec_from_file_location(PLUGIN, force_scaling.__file__)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[PLUGIN] = mod
        spec.loader.exec_module(mod)
    return mod.ForceScaling


EXAMPLE = ROOT / "examples" / "admittance" / "src"
"""Where the example plug-in's package lives in the repository."""


def example_plugin() -> str:
    """The example plug-in's controller name (``examples/admittance``): its entry point
    where it is installed, else its package imported from the repository and registered
    (:func:`amplifier.register_controller`)."""
    import amplifier
    from amplifier.controllers import registry

    if "admittance" not in registry.names():
        sys.path.insert(0, str(EXAMPLE))
        from amplifier_admittance import Admittance

        amplifier.register_controller(Admittance)
    return "admittance"


def actuator_timings(duration: float = 20.0, repeat: int = 5, sweep_n: int = 0) -> list[dict]:
    """Per-control-sample time of every bundled controller on both actuators, in one run
    (issue 21, item 5; issue 23, item 3): the least CPU seconds of the loop
    (:meth:`amplifier.compiled.Batch.run`, :func:`kernel_times` on the thread's clock: what
    a shared machine's load does not inflate) over ``repeat`` compiled simulations of
    ``duration`` s at 1 kHz (the repetitions go round the rows, so the load falls on all of
    them alike), divided by the control samples; ``wall`` the least ``solver.wall_time``.

    Each row has ``ratio_fs``: against ``force_scaling`` on the same actuator;
    ``ratio_single``: against ``force_scaling`` on the single chamber. A ``plugin`` row per
    actuator runs :func:`plugin_force_scaling` (a law outside the bundled set) against the
    bundled ``force_scaling`` (``ratio_fs``), and an ``admittance`` row the example plug-in
    (:func:`example_plugin`: its admittance law around ``force_scaling`` as its servo).
    With ``sweep_n``, each actuator's ``force_scaling`` row gains ``variant``: the CPU seconds per variant of a sweep of
    ``sweep_n`` variants run as a worker runs them (:func:`sweep_variant_cost`), ``run``:
    the CPU seconds of one run simulated and judged as ``hpa run`` does it, and
    ``variant_ratio``, the first over the second.
    """
    from amplifier import api, assemble, compiled

    compiled.warmup()
    Plugin = plugin_force_scaling()
    example = example_plugin()
    runs = []
    for actuator, (name, overrides) in ACTUATORS.items():
        common = overrides + [f"simulation.duration={duration}", "simulation.control_rate=1000",
                              "simulation.output_rate=1000"]

        def load(spec, common=common, name=name):
            return api.load(name, common + ["controller=" + json.dumps(spec)])

        for cname, spec in ACTUATOR_CONTROLLERS.items():
            runs.append((actuator, cname, load(spec), None))
        fs = load(ACTUATOR_CONTROLLERS["force_scaling"])
        info = assemble.plant_info(assemble.plant_model(fs), 1.0 / 1000.0)
        runs.append((actuator, "plugin", fs, lambda fs=fs, info=info: Plugin(fs.controller,
                                                                             info)))
        runs.append((actuator, example, load({"type": example, "rho": 4.0}), None))
    walls, cpus, methods = {}, {}, {}
    for actuator, cname, s, make in runs:  # compile (or load) every law's loop first
        tr = api.simulate(s, None if make is None else make())
        methods[(actuator, cname)] = tr.solver["method"]
        walls[(actuator, cname)] = cpus[(actuator, cname)] = math.inf
    for _ in range(repeat):
        for actuator, cname, s, make in runs:
            tr, kernel = kernel_times(lambda: api.simulate(s, None if make is None else make()),
                                      time.thread_time)
            walls[(actuator, cname)] = min(walls[(actuator, cname)], tr.solver["wall_time"])
            cpus[(actuator, cname)] = min(cpus[(actuator, cname)], sum(kernel))
    samples = int(round(duration * 1000.0))
    single = cpus[("single", "force_scaling")]
    rows = []
    for (actuator, cname), cpu in cpus.items():
        fs = cpus[(actuator, "force_scaling")]
        rows.append({"actuator": actuator, "controller": cname,
                     "wall": walls[(actuator, cname)], "cpu": cpu, "per_sample": cpu / samples,
                     "ratio_fs": cpu / fs, "ratio_single": cpu / single,
                     "method": methods[(actuator, cname)]})
    if sweep_n:
        for actuator, (name, overrides) in ACTUATORS.items():
            row = next(r for r in rows if r["actuator"] == actuator
                       and r["controller"] == "force_scaling")
            s = api.load(name, overrides + [f"simulation.duration={duration}"])
            run = math.inf
            for _ in range(3):  # one run as hpa run judges it: simulate, then the verdict
                t0 = time.thread_time()
                api.judge(api.simulate(s))
                run = min(run, time.thread_time() - t0)
            row["run"] = run
            row["variant"] = sweep_variant_cost(name, overrides, duration, sweep_n)
            row["variant_ratio"] = row["variant"] / run
    return rows


def sweep_variant_cost(name: str, overrides, duration: float, n: int) -> float:
    """CPU seconds per variant of ``n`` variants of ``controller.rho`` (1..7) on scenario
    ``name`` run as a sweep's worker runs them (build, simulate, judge, the row; one
    process, the pool's round trip apart), the best of two passes."""
    from amplifier import sweeps as sweep

    ctx, axes = sweep.prepare(name, ["controller.rho=1:7:lin:%d" % n],
                              overrides=list(overrides) + [f"simulation.duration={duration}"])
    sweep._warm(ctx)
    values = list(sweep.variants(axes, None, 0))
    sweep.run_variant(ctx, values[0], None)
    best = math.inf
    for _ in range(2):
        t0 = time.thread_time()
        rows = [sweep.run_variant(ctx, v, None) for v in values]
        best = min(best, (time.thread_time() - t0) / len(values))
        assert all(r["status"] == "ok" for r in rows), rows[:1]
    return best


def law_replay_timings(duration: float = 5.0, repeat: int = 80) -> list[dict]:
    """Per-control-sample CPU seconds of each bundled controller's compiled law and storage
    alone, on both actuators (:data:`ACTUATORS`, :data:`ACTUATOR_CONTROLLERS`).

    Each controller runs its actuator's task once on the Python path, which records the
    measurement at every control sample; its compiled law module
    (:func:`amplifier.compiled.law_module`) then runs ``sample`` and ``storage`` over that
    sequence in one compiled loop, from the law's initial state, ``repeat`` times, the
    repetitions going round the rows (a shared machine's slow spells spread over all of
    them); the least time counts. The law sees what it saw in the run (its commands do not
    feed back), so the figure is the law's own arithmetic. Rows: ``actuator``,
    ``controller``, ``per_sample`` s, ``ratio_fs`` (against ``force_scaling``'s law on the
    same actuator)."""
    import numba

    from amplifier import api, assemble, compiled, simulation
    from amplifier.controllers import registry, signals

    fast = compiled.prepared(True)
    cases = []
    for actuator, (name, overrides) in ACTUATORS.items():
        common = overrides + [f"simulation.duration={duration}", "simulation.control_rate=1000",
                              "simulation.output_rate=1000"]
        for cname, spec in ACTUATOR_CONTROLLERS.items():
            s = api.load(name, common + ["controller=" + json.dumps(spec)])
            c = registry.build(s.controller, assemble.plant_info(
                assemble.plant_model(s), 1.0 / s.simulation.control_rate), s.base_dir)
            flat = c.flat_law()
            k0, st0 = flat.k.copy(), flat.st.copy()
            seen = []
            sample_python = c.sample

            def record(m, sample_python=sample_python, seen=seen):
                seen.append((m.t, m.x, m.v, m.p, m.T, m.p2, m.Fh, m.Fe))
                return sample_python(m)

            c.sample = record
            c.flat_law = lambda: None
            simulation.simulate(s, c)
            M = np.full((len(seen), signals.N_MEASUREMENT), np.nan)
            for i, row in enumerate(seen):
                M[i, [signals.M_T, signals.M_X, signals.M_V, signals.M_P, signals.M_TEMP,
                      signals.M_P2, signals.M_FH, signals.M_FE]] = row
            law = compiled.law_module(fast, flat)
            run = _replay_loop(numba, law.sample, law.storage)
            cmd = np.zeros(signals.N_COMMAND)
            run(k0.copy(), st0.copy(), M, cmd)  # compiled before the clock runs
            cases.append((actuator, cname, run, k0, st0, M, cmd))
    best = [math.inf] * len(cases)
    for _ in range(repeat):
        for j, (_, _, run, k0, st0, M, cmd) in enumerate(cases):
            k, st = k0.copy(), st0.copy()
            t0 = time.thread_time()
            run(k, st, M, cmd)
            best[j] = min(best[j], (time.thread_time() - t0) / M.shape[0])
    fs = {a: t for (a, c, *_), t in zip(cases, best) if c == "force_scaling"}
    return [{"actuator": a, "controller": c, "per_sample": t, "ratio_fs": t / fs[a]}
            for (a, c, *_), t in zip(cases, best)]


def _replay_loop(numba, sample, storage):
    """A compiled loop over a measurement sequence: ``sample`` then ``storage`` at each."""
    @numba.njit
    def run(k, st, M, cmd):
        acc = 0.0
        for i in range(M.shape[0]):
            sample(k, st, M[i], cmd)
            acc += storage(k, st, M[i])
        return acc
    return run


def print_law_replay_timings(rows: list[dict]) -> None:
    """The table of :func:`law_replay_timings`."""
    print(f"{'actuator':15} {'controller':22} {'law+storage/sample':>19} {'x fs law':>9}")
    for r in rows:
        print(f"{r['actuator']:15} {r['controller']:22} {r['per_sample'] * 1e9:15.0f} ns "
              f"{r['ratio_fs']:9.2f}")


def print_actuator_timings(rows: list[dict]) -> None:
    """The table of :func:`actuator_timings`."""
    print(f"{'actuator':15} {'controller':22} {'CPU/sample':>11} {'x fs':>6} {'x single fs':>11}"
          f" {'sweep CPU/variant':>18}  path")
    for r in rows:
        sweep = (f"{r['variant'] * 1e3:7.1f} ms {r['variant_ratio']:4.2f}x run" if "variant" in r
                 else "")
        print(f"{r['actuator']:15} {r['controller']:22} {r['per_sample'] * 1e6:8.2f} us "
              f"{r['ratio_fs']:6.2f} {r['ratio_single']:11.2f} {sweep:>18}  "
              + ("compiled law" if "controller law" in r["method"] else "Python"))


def print_controller_timings(rows: list[dict]) -> None:
    """The table of :func:`controller_timings`."""
    sweep = "sweep_wall" in rows[0] if rows else False
    print(f"{'controller timing':24} {'controller':22} {'sim wall':>10} {'x fs':>6}"
          + (f" {'sweep wall':>10} {'x fs':>6}" if sweep else "") + "  path")
    for r in rows:
        line = f"{r['task']:24} {r['controller']:22} {r['wall'] * 1e3:8.1f} ms {r['ratio']:6.2f}"
        if sweep:
            line += f" {r['sweep_wall']:8.2f} s  {r['sweep_ratio']:6.2f}"
        print(line + "  " + ("compiled law" if "controller law" in r["method"] else "Python"))


def dask_sweep_rate(scenario_path: str, n: int, workers: int = 2,
                    duration: float | None = None, vary=None) -> dict:
    """:func:`sweep_rate` on a ``dask.distributed.LocalCluster`` of ``workers`` processes
    (one thread each, loopback only); the cluster's own start is not counted."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        out = sweep_rate(scenario_path, n, duration, "dask", cluster.scheduler_address,
                         vary=vary)
    out["jobs"] = workers
    return out


SWEEP_MEMORY_PROBE = """
import json, resource, sys, tempfile
from pathlib import Path
from amplifier import sweeps as sweep
n = int(sys.argv[2])
ctx, axes = sweep.prepare(sys.argv[1], [f"environment.0.mass=5:15:lin:{n}"])
with tempfile.TemporaryDirectory() as tmp:
    res = sweep.run_sweep(ctx, axes, Path(tmp) / "sw", progress=False, report=False)
print(json.dumps({"n": res.computed,
                  "parent_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "worker_kib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))
"""


def sweep_memory(scenario_path: str, sizes=(100, 800)) -> list[dict]:
    """Peak RSS of a sweep's parent and of its largest worker, in fresh processes, for two
    sweep sizes: it must not grow with the number of variants."""
    out = []
    for n in sizes:
        proc = subprocess.run([sys.executable, "-c", SWEEP_MEMORY_PROBE, scenario_path, str(n)],
                              capture_output=True, text=True, check=True, cwd=str(ROOT))
        out.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return out


# ------------------------------------------------------------------ sweep speed (issue 12 item 5)


def floor_rk4(s, repeat: int = 20) -> dict:
    """The floor of a simulation of ``s`` (:func:`floor_runner`), best of ``repeat``:
    ``{"wall": s, "evals", "intervals", "y": the last state}``; the compile not counted."""
    once = floor_runner(s)
    best, evals, y = math.inf, 0, None
    for _ in range(repeat):
        w, evals, y = once()
        best = min(best, w)
    return {"wall": best, "evals": evals, "intervals": once.intervals, "y": y}


def floor_runner(s):
    """The floor of a simulation of ``s``: a bare compiled RK4 loop over the same right-hand
    side (the compiled :func:`amplifier.plant.evaluate`, inlined as in the kernel) with the
    compiled ``force_scaling`` law, five evaluations per control interval (the measurement
    at ``(t, y)``, then ``k1`` with the new command and ``k2, k3, k4``), nothing recorded,
    no error estimate, no physical-state check. Returns ``once()``, which runs it and gives
    ``(wall s, evaluations, last state)`` (compiled before it is returned); ``once.cpu``
    is then the thread's CPU seconds of that run (on a shared machine, what the wall time
    would be on an idle core)."""
    import numba

    from amplifier import assemble, compiled, plant
    from amplifier.controllers import force_scaling

    k = compiled.kernels(True)
    ev = k.modules[plant.__name__].evaluate  # inline="always" (amplifier.compiled.INLINE)
    from amplifier.controllers import protocol

    law = compiled.law_module(k, protocol.find(_controller(s))).force_scaling_law
    X, V, TEMP, SPOOL = plant.X, plant.V, plant.TEMP, plant.SPOOL
    O_P, O_FH, O_FE, P_TAU = plant.O_P, plant.O_FH, plant.O_FE, plant.P_TAU

    I_U = plant.I_U

    @numba.njit(**compiled.JIT_OPTIONS)  # compiled as the kernels are
    def loop(n, dt, y, P, hp, env, cp, cst, w, k1, k2, k3, k4, z, meas, out):
        m = y.shape[0]
        for i in range(n):
            t = i * dt
            w[I_U] = 0.0
            ev(t, y, w, P, hp, env, k4, meas)  # the measurement at (t, y)
            u = law(cp, cst, t, y[X], y[V], meas[O_P], y[TEMP], meas[O_FH], meas[O_FE])
            w[I_U] = u
            if P[P_TAU] <= 0.0:
                y[SPOOL] = min(max(u, -1.0), 1.0)
            ev(t, y, w, P, hp, env, k1, out)
            for q in range(m):
                z[q] = y[q] + 0.5 * dt * k1[q]
            ev(t + 0.5 * dt, z, w, P, hp, env, k2, out)
            for q in range(m):
                z[q] = y[q] + 0.5 * dt * k2[q]
            ev(t + 0.5 * dt, z, w, P, hp, env, k3, out)
            for q in range(m):
                z[q] = y[q] + dt * k3[q]
            ev(t + dt, z, w, P, hp, env, k4, out)
            for q in range(m):
                y[q] = y[q] + (dt / 6.0) * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q])
        return 5 * n

    ctl = _controller(s)
    model = assemble.plant_model(s, rho=ctl.rho)
    y0 = assemble.initial_state(s, model)
    dt = 1.0 / s.simulation.control_rate
    n = int(round(s.simulation.duration / dt))

    def once():
        cp = np.array(ctl.law_numbers, dtype=float)
        cp[force_scaling.K_OFFSET] = ctl.force_offset
        cst = np.zeros(force_scaling.N_S)
        cst[:] = np.array(ctl.law_state, dtype=float)
        yy = np.array(y0, dtype=float)
        arrs = [np.zeros(plant.N_STATES) for _ in range(5)] + [np.zeros(plant.N_OUTPUTS)
                                                               for _ in range(2)]
        c0, t0 = time.thread_time(), time.perf_counter()
        e = loop(n, dt, yy, model.params, model.human_profile, model.environment, cp, cst,
                 plant.inputs(), *arrs)
        once.cpu = time.thread_time() - c0
        return time.perf_counter() - t0, e, yy

    once()  # compile
    once.intervals = n
    return once


def kernel_times(fn, clock=time.perf_counter):
    """``(result of fn(), [seconds of each compiled-kernel run inside it])``: the time of
    :meth:`amplifier.compiled.Batch.run` alone (the loop's compiled calls, no set-up, no
    columns, no judge); ``clock`` the clock (``time.thread_time``: CPU seconds)."""
    from amplifier import compiled

    orig = compiled.Batch.run
    seen: list[float] = []

    def timed(self, *a, **kw):
        t0 = clock()
        try:
            return orig(self, *a, **kw)
        finally:
            seen.append(clock() - t0)

    compiled.Batch.run = timed
    try:
        return fn(), seen
    finally:
        compiled.Batch.run = orig


SPEED_VARY = ("controller.rho=1:7:lin:100", "actuator.heat_transfer.K=0.05:5:log:100")
"""The 10,000-variant sweep of the paper task (``hpa sweep --vary`` twice)."""


def variant_cost(scenario_path: str, n: int = 200, repeat: int = 3) -> dict:
    """One process, ``n`` variants of :data:`SPEED_VARY` run as a sweep's worker runs them
    (:func:`amplifier.sweeps.run_variant`: build, simulate, judge, the row), against the
    compiled kernel's time on the same variants: ``{"variant": s, "kernel": s, "ratio"}``
    per variant (best of ``repeat`` passes; the round trip to the pool is not in it), and the
    same in the thread's CPU seconds (``variant_cpu``, ``kernel_cpu``, ``ratio_cpu``: what
    a shared machine's load does not inflate)."""
    from amplifier import sweeps as sweep

    ctx, axes = sweep.prepare(scenario_path, list(SPEED_VARY))
    sweep._warm(ctx)
    values = list(itertools.islice(sweep.variants(axes, None, 0), n))
    for v in values[:5]:
        sweep.run_variant(ctx, v, None)
    best = {"wall": [math.inf, math.inf], "cpu": [math.inf, math.inf]}
    for _ in range(repeat):
        for key, clock in (("wall", time.perf_counter), ("cpu", time.thread_time)):
            t0 = clock()
            rows, ks = kernel_times(lambda: [sweep.run_variant(ctx, v, None) for v in values],
                                    clock)
            spent = clock() - t0
            assert all(r["status"] == "ok" for r in rows), [r for r in rows
                                                            if r["status"] != "ok"][:1]
            best[key] = [min(best[key][0], spent / n), min(best[key][1], sum(ks) / n)]
    (best_v, best_k), (cpu_v, cpu_k) = best["wall"], best["cpu"]
    return {"n": n, "variant": best_v, "kernel": best_k, "ratio": best_v / best_k,
            "variant_cpu": cpu_v, "kernel_cpu": cpu_k, "ratio_cpu": cpu_v / cpu_k}


def hpa_sweep_wall(scenario_path: str, jobs: int = 2, vary=SPEED_VARY,
                   extra=()) -> dict:
    """Wall time of ``hpa sweep SCENARIO --vary ... --jobs N`` in a fresh process (imports,
    the pool, every variant, the report), with the 1-minute load average before and after
    and the CPU seconds of the command and its workers (``cpu``: on a shared machine,
    ``cpu / jobs`` is what the wall time would be on ``jobs`` idle cores)."""
    import resource

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "amplifier", "sweep", scenario_path, "--out",
               str(Path(tmp) / "sw"), "--jobs", str(jobs), "--no-progress", *extra]
        for v in vary:
            cmd += ["--vary", v]
        load0 = os.getloadavg()[0]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=str(ROOT))
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        if proc.returncode > 1:
            raise RuntimeError(f"hpa sweep failed ({proc.returncode}): {proc.stderr.strip()}")
        with open(Path(tmp) / "sw" / "results.csv") as fh:
            n = sum(1 for _ in fh) - 1
    return {"n": n, "wall": wall, "cpu": cpu, "jobs": jobs, "load_before": load0,
            "load_after": os.getloadavg()[0]}


def sweep_targets(scenario_path: str, repeat: int = 20, variants: int = 200,
                  dask_n: int = 2000) -> dict:
    """Issue 12 item 5, in one run: the floor ratio, a variant's cost over its kernel time,
    the 10,000-variant ``hpa sweep --jobs 2`` and Dask (2 workers) against the local pool."""
    from amplifier import compiled, scenario, simulation

    compiled.warmup()
    s = scenario.load(scenario_path)
    once = floor_runner(s)
    floor = {"wall": math.inf, "cpu": math.inf, "intervals": once.intervals}
    t_sim, t_kernel, cpu_kernel, tr = math.inf, math.inf, math.inf, None
    for i in range(2 * repeat):  # interleaved: a shared machine's load hits both alike
        w, floor["evals"], _y = once()
        floor["wall"], floor["cpu"] = min(floor["wall"], w), min(floor["cpu"], once.cpu)
        t0 = time.perf_counter()
        if i % 2:  # the kernel's CPU seconds (thread_time) and its wall time, alternately
            tr, ks = kernel_times(lambda: simulation.simulate(s, compiled=True), time.thread_time)
            cpu_kernel = min(cpu_kernel, sum(ks))
        else:
            tr, ks = kernel_times(lambda: simulation.simulate(s, compiled=True))
            t_sim = min(t_sim, time.perf_counter() - t0)
            t_kernel = min(t_kernel, sum(ks))
    cost = variant_cost(scenario_path, variants)
    big = hpa_sweep_wall(scenario_path, 2)
    local = sweep_rate(scenario_path, dask_n, None, jobs=2, vary=SPEED_VARY)
    dk = dask_sweep_rate(scenario_path, dask_n, 2, None, vary=SPEED_VARY)
    out = {"floor": floor, "kernel": t_kernel,
           "simulate": t_sim, "evals": tr.solver["rhs_evaluations"],
           "floor_ratio_kernel": t_kernel / floor["wall"], "kernel_cpu": cpu_kernel,
           "floor_ratio_kernel_cpu": cpu_kernel / floor["cpu"],
           "floor_ratio_simulate": t_sim / floor["wall"], "variant_cost": cost,
           "sweep_10k": big, "local": local, "dask": dk, "dask_ratio": dk["rate"] / local["rate"]}
    ok = lambda c: "yes" if c else "NO"  # noqa: E731
    print(f"floor (bare compiled RK4, 5 evaluations per interval, {floor['intervals']} "
          f"intervals): {floor['wall'] * 1e3:.2f} ms; hpa's kernel {t_kernel * 1e3:.2f} ms "
          f"({tr.solver['rhs_evaluations']} evaluations), simulate() {t_sim * 1e3:.2f} ms: "
          f"kernel / floor {out['floor_ratio_kernel']:.2f}x (<= 1.3: "
          f"{ok(out['floor_ratio_kernel'] <= 1.3)}), simulate / floor "
          f"{out['floor_ratio_simulate']:.2f}x; in CPU seconds: floor {floor['cpu'] * 1e3:.2f} ms, "
          f"kernel {cpu_kernel * 1e3:.2f} ms, {out['floor_ratio_kernel_cpu']:.2f}x")
    print(f"a sweep's variant ({cost['n']} variants, one process): {cost['variant'] * 1e3:.2f} ms "
          f"against its kernel {cost['kernel'] * 1e3:.2f} ms: {cost['ratio']:.2f}x (<= 1.2: "
          f"{ok(cost['ratio'] <= 1.2)}); in CPU seconds {cost['variant_cpu'] * 1e3:.2f} against "
          f"{cost['kernel_cpu'] * 1e3:.2f} ms, {cost['ratio_cpu']:.2f}x")
    print(f"hpa sweep, {big['n']} variants, --jobs 2: {big['wall']:.1f} s (<= 40 s: "
          f"{ok(big['wall'] <= 40.0 and big['n'] == 10000)}); load average "
          f"{big['load_before']:.2f} before, {big['load_after']:.2f} after; "
          f"{big['cpu']:.1f} CPU s, {big['cpu'] / big['jobs']:.1f} s on {big['jobs']} idle "
          f"cores; per variant {big['cpu'] / big['n'] * 1e3:.2f} CPU ms against the "
          f"kernel's {t_kernel * 1e3:.2f} ms ({big['cpu'] / big['n'] / t_kernel:.2f}x)")
    print(f"Dask LocalCluster of 2 workers against the local pool of 2 ({dask_n} variants): "
          f"{dk['rate']:.1f} against {local['rate']:.1f} variants/s, {out['dask_ratio']:.2f}x "
          f"(within 20 %: {ok(out['dask_ratio'] >= 0.8)})")
    return out


# ------------------------------------------------------------------ main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper-sinusoid.yaml"))
    ap.add_argument("--b2-duration", type=float, default=2.0,
                    help="simulated seconds for B2, extrapolated to the full duration")
    ap.add_argument("--repeat", type=int, default=20,
                    help="repeats of the compiled rows (best of; the Python-controller row "
                         "gets a quarter of them)")
    ap.add_argument("--sweep", type=int, default=600, help="variants of the sweep row")
    ap.add_argument("--sweep-duration", type=float, metavar="S",
                    help="simulated seconds of each sweep variant (default: the scenario's)")
    ap.add_argument("--dask", type=int, default=0, metavar="WORKERS",
                    help="also run the sweep row on a Dask LocalCluster of this many workers "
                         "against a local pool of as many processes (0: skip)")
    ap.add_argument("--quick", action="store_true", help="B1 and pure over 2 s, extrapolated")
    ap.add_argument("--continuous", default=str(ROOT / "benchmarks" / "valve-spring.yaml"),
                    help="continuous open-loop scenario of the continuous-control row")
    ap.add_argument("--only-continuous", action="store_true",
                    help="run the continuous-control row only")
    ap.add_argument("--json", type=Path, help="also write the numbers to this file")
    ap.add_argument("--timings-only", action="store_true",
                    help="only the controller-timing table (paper task and a 20 s lift)")
    ap.add_argument("--timing-sweep", type=int, default=100, metavar="N",
                    help="variants of each controller's sweep in the timing table (0: none)")
    ap.add_argument("--timing-sweep-duration", type=float, default=None, metavar="S",
                    help="simulated seconds of each variant of the timing table's sweeps "
                         "(default: the task's own duration)")
    ap.add_argument("--actuators-only", action="store_true",
                    help="only the per-sample table of every controller on both actuators "
                         "(actuator_timings), with the out-of-package copy of force_scaling")
    ap.add_argument("--actuator-duration", type=float, default=20.0, metavar="S",
                    help="simulated seconds of each run of the actuator table")
    ap.add_argument("--actuator-sweep", type=int, default=50, metavar="N",
                    help="variants of the actuator table's sweep rows (0: none)")
    ap.add_argument("--law-replay", action="store_true",
                    help="only the laws alone, replayed without the plant (law_replay_timings)")
    ap.add_argument("--replay-duration", type=float, default=5.0, metavar="S",
                    help="simulated seconds of the run each law replays")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--sweep-targets", action="store_true",
                    help="only issue 12's sweep speed targets (sweep_targets): the floor "
                         "ratio, a variant against its kernel, 10,000 variants on 2 cores, Dask")
    args = ap.parse_args(argv)
    if args.child:
        child(args.child)
        return 0
    if args.sweep_targets:
        doc = sweep_targets(args.scenario, args.repeat)
        if args.json:
            args.json.write_text(json.dumps(doc, indent=2, default=str) + "\n")
        return 0

    from amplifier import compiled, passivity, scenario

    if not compiled.available():
        print("numba is not installed (pip install numba): only the baselines and the "
              "pure-Python path can run", file=sys.stderr)
        return 1
    if args.only_continuous:
        c = continuous_row(args.continuous, args.repeat)
        print_continuous(c)
        if args.json:
            args.json.write_text(json.dumps({"continuous": c}, indent=2, default=str) + "\n")
        return 0
    if args.law_replay:
        replay = law_replay_timings(args.replay_duration)
        print_law_replay_timings(replay)
        if args.json:
            args.json.write_text(json.dumps({"law_replay": replay}, indent=2) + "\n")
        return 0
    actuators = actuator_timings(args.actuator_duration, sweep_n=args.actuator_sweep)
    print_actuator_timings(actuators)
    if args.json and args.actuators_only:
        args.json.write_text(json.dumps({"actuators": actuators}, indent=2, default=str) + "\n")
    if args.actuators_only:
        return 0
    tasks = [(args.scenario, scenario.load(args.scenario).simulation.duration),
             (str(ROOT / "scenarios" / "hot-supply.yaml"), 20.0)]
    timings = controller_timings(tasks, sweep_n=args.timing_sweep,
                                 sweep_duration=args.timing_sweep_duration)
    if args.timings_only:
        print_controller_timings(timings)
        return 0
    s = scenario.load(args.scenario)
    D = s.simulation.duration
    rows = {}

    # compile time, in fresh processes with a private cache: cold, then filled
    with tempfile.TemporaryDirectory() as cache:
        cold = fresh_process(args.scenario, cache)
        disk = fresh_process(args.scenario, cache)
    compiled.warmup()

    # the project's paths
    t_batch, tr_batch = best_of(lambda: run_project(s, "batch"), args.repeat)
    s_dopri = scenario.load(args.scenario, ["simulation.method=dopri5"])
    t_dopri, tr_dopri = best_of(lambda: run_project(s_dopri, "batch"), args.repeat)
    rep_int = max(1, args.repeat // 4)
    t_int, tr_int = best_of(lambda: run_project(s, "interval"), rep_int)
    short = D if not args.quick else min(D, 2.0)
    s_short = s if short == D else scenario.load(args.scenario, [f"simulation.duration={short}"])
    t_pure, tr_pure = best_of(lambda: run_project(s_short, "pure"), 1)
    b1 = baseline_b1(s_short, short)
    b1_tight = baseline_b1(s_short, short, rtol=1e-9, atol_factor=1e-3)
    b2_d = min(args.b2_duration, D)
    b2 = baseline_b2(s, b2_d)

    conv_d = min(D, 2.0)  # a converged reference: B1 at rtol 1e-10 over the first 2 s
    conv = baseline_b1(s if conv_d == D else scenario.load(
        args.scenario, [f"simulation.duration={conv_d}"]), conv_d, rtol=1e-10,
        atol_factor=1e-4)["samples"]

    scale_short, scale_b2 = D / short, D / b2_d
    B1 = b1["wall"] * scale_short
    B2 = b2["wall"] * scale_b2
    ref = b1["samples"]
    tight = b1_tight["samples"]

    def judge(tr):
        return passivity.judge(tr, s.monitor.storage, s.monitor.tolerance).energy_balance[
            "exergy_residual"]

    rows["B1 solve_ivp LSODA 1e-6, per period"] = dict(wall=B1, diff=(0.0, ""), residual=None,
                                                       conv=max_rel_diff(b1["samples"], conv),
                                                       note=f"{short:g} s run" + (
                                                           f" x{scale_short:g}" if scale_short != 1 else ""))
    rows["B1 tightened, LSODA 1e-9"] = dict(wall=b1_tight["wall"] * scale_short,
                                             diff=max_rel_diff(tight, ref), residual=None,
                                             conv=max_rel_diff(tight, conv),
                                             note="diagnostic: an accurate B1")
    rows["B2 control.input_output_response"] = dict(
        wall=B2, diff=max_rel_diff(b2["samples"], ref), residual=None,
        conv=max_rel_diff(b2["samples"], conv),
        note=f"{b2_d:g} s run x{scale_b2:g}")
    rows["project, pure Python"] = dict(wall=t_pure * scale_short,
                                        diff=max_rel_diff(samples_of(tr_pure), ref),
                                        conv=max_rel_diff(samples_of(tr_pure), conv),
                                        residual=judge(tr_pure),
                                        note="" if scale_short == 1 else f"{short:g} s run x{scale_short:g}")
    def per_interval(tr):
        return f"{tr.solver['rhs_evaluations'] / max(tr.n - 1, 1):.2f} evaluations per interval"

    rows["compiled, controller in Python"] = dict(wall=t_int, diff=max_rel_diff(samples_of(tr_int), ref),
                                                  conv=max_rel_diff(samples_of(tr_int), conv),
                                                  residual=judge(tr_int),
                                                  note=f"best of {rep_int}")
    rows["compiled, controller law compiled"] = dict(wall=t_batch,
                                                     diff=max_rel_diff(samples_of(tr_batch), ref),
                                                     conv=max_rel_diff(samples_of(tr_batch), conv),
                                                     residual=judge(tr_batch),
                                                     note=f"best of {args.repeat}, rk4; "
                                                          + per_interval(tr_batch))
    rows["  the same, method dopri5"] = dict(wall=t_dopri,
                                             diff=max_rel_diff(samples_of(tr_dopri), ref),
                                             conv=max_rel_diff(samples_of(tr_dopri), conv),
                                             residual=judge(tr_dopri),
                                             note=f"best of {args.repeat}; " + per_interval(tr_dopri))
    rows["compiled, 1st call, empty cache"] = dict(wall=cold["first"], diff=None, residual=None,
                                                   note="fresh process, compile included")
    rows["compiled, 1st call, disk cache"] = dict(wall=disk["first"], diff=None, residual=None,
                                                  note="fresh process, cache load included")
    rows["hpa run, total"] = dict(wall=hpa_run(args.scenario, True), diff=None, residual=None,
                                  note="fresh process, run folder and figures")
    rows["hpa run --no-plots, total"] = dict(wall=hpa_run(args.scenario, False), diff=None,
                                             residual=None, note="fresh process, no figures")
    sw = sweep_rate(args.scenario, args.sweep, args.sweep_duration)
    mem = sweep_memory(args.scenario)
    dk = None
    if args.dask:
        dk = {"local": sweep_rate(args.scenario, args.sweep, args.sweep_duration,
                                  jobs=args.dask),
              "dask": dask_sweep_rate(args.scenario, args.sweep, args.dask,
                                      args.sweep_duration)}

    cont = continuous_row(args.continuous, args.repeat)

    # ---- print
    print(f"scenario {s.name}: {D:g} s simulated, control {s.simulation.control_rate:g} Hz, "
          f"output {s.simulation.output_rate:g} Hz, rtol {s.simulation.rtol:g}, "
          f"{os.cpu_count()} cores; python {sys.version.split()[0]}, numba "
          f"{__import__('numba').__version__}")
    print(f"{'':35} {'wall':>10} {'x B1':>7} {'x B2':>7} {'rel diff vs B1':>16} "
          f"{'vs converged':>16} {'exergy res':>10}  note")
    tight_diffs = {name: max_rel_diff(samples_of(tr), tight)[0]
                   for name, tr in (("batch", tr_batch), ("interval", tr_int))}

    def dtext(d):
        return "" if d is None else (f"{d[0]:.1e} ({d[1]})" if d[1] else "-")

    for name, r in rows.items():
        wall = r["wall"]
        w = f"{wall * 1e3:7.1f} ms" if wall < 1 else f"{wall:7.2f} s "
        res = "" if r["residual"] is None else f"{r['residual']:.1e}"
        print(f"{name:35} {w:>10} {B1 / wall:7.1f} {B2 / wall:7.1f} {dtext(r['diff']):>16} "
              f"{dtext(r.get('conv')):>16} {res:>10}  {r['note']}")
    print(f"rel diff: max over x, v, p, T, m of max|a - b| / max|b| over the 1 kHz samples; "
          f"converged = B1 at rtol 1e-10 (atol x 1e-4) over the first {conv_d:g} s")
    print(f"compile (empty cache, fresh process): first call {cold['first']:.2f} s, then "
          f"{cold['warm'] * 1e3:.1f} ms; with the disk cache: first call {disk['first']:.2f} s "
          f"(imports {disk['imports']:.2f} s)")
    print(f"sweep ({sw['jobs']} processes, {args.sweep_duration or D:g} s variants, rows in results.csv): "
          f"{sw['n']} variants in {sw['wall']:.2f} s, {sw['rate']:.1f} variants/s with the pool's "
          f"start: 10,000 variants in about {10000 / sw['rate']:.0f} s")
    if dk is not None:
        lo, da = dk["local"], dk["dask"]
        print(f"sweep, Dask against the local pool ({args.dask} workers each, {sw['n']} "
              f"variants): local {lo['rate']:.1f} variants/s, Dask LocalCluster "
              f"{da['rate']:.1f} variants/s ({da['rate'] / lo['rate']:.2f}x)")
    print("sweep memory (peak RSS, fresh processes): " + "; ".join(
        f"{m['n']} variants: parent {m['parent_kib'] / 1024:.0f} MiB, largest worker "
        f"{m['worker_kib'] / 1024:.0f} MiB" for m in mem))
    print_controller_timings(timings)
    print_continuous(cont)
    t_best = rows["compiled, controller law compiled"]["wall"]
    r_res = rows["compiled, controller law compiled"]["residual"]
    d_best = rows["compiled, controller law compiled"]["diff"][0]
    d_int = rows["compiled, controller in Python"]["diff"][0]
    d_tight = max(tight_diffs.values())
    ok = lambda c: "yes" if c else "NO"  # noqa: E731
    print("targets: "
          f"compiled >= 20x B1: {ok(B1 / t_best >= 20)} ({B1 / t_best:.0f}x; Python controller "
          f"{B1 / t_int:.0f}x); >= 100x B2: {ok(B2 / t_best >= 100)} ({B2 / t_best:.0f}x); "
          f"residual < 1e-6: {ok(r_res < 1e-6)}; match B1 to 1e-4: {ok(max(d_best, d_int) < 1e-4)} "
          f"({max(d_best, d_int):.1e}; B1 itself is {rows['B1 solve_ivp LSODA 1e-6, per period']['conv'][0]:.1e} "
          f"from converged, the compiled path {rows['compiled, controller law compiled']['conv'][0]:.1e}; "
          f"against the tightened B1: {ok(d_tight < 1e-4)} ({d_tight:.1e})); "
          f"10 s in < 10 ms: {ok(t_best < 0.01)} ({t_best * 1e3:.1f} ms); "
          f"hpa run < 3 s: {ok(rows['hpa run, total']['wall'] < 3.0)} "
          f"({rows['hpa run, total']['wall']:.2f} s); "
          f"10,000-variant sweep < 30 s: {ok(10000 / sw['rate'] < 30.0)} "
          f"({10000 / sw['rate']:.0f} s)")
    if args.json:
        doc = {name: {k: v for k, v in r.items()} for name, r in rows.items()}
        doc["sweep"] = sw
        doc["sweep_memory"] = mem
        doc["sweep_dask"] = dk
        doc["continuous"] = cont
        doc["compile"] = {"cold": cold, "disk": disk}
        doc["B1"], doc["B2"] = B1, B2
        doc["controller_timings"] = timings
        args.json.write_text(json.dumps(doc, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Tests of the controllers (controllers/): configs, the passive design, wrappers, sensors.

- every registered controller has a strict ``Config`` with a ``type`` literal and units;
- wrappers validate their ``inner`` controller through the registry and round-trip;
- ``passive_force_scaling`` on the nominal plant (adiabatic, valve never saturated, fast
  sampling, exact Fh and Fe): its own storage ``S6 = ML v^2/2 + (ML/(Mp beta)) e^2/2``
  obeys ``dS6/dt = s - lambda (ML/(Mp beta)) e^2 <= s`` along the simulated trajectory, the
  residual shrinking with the control period; with the tank the monitor's ``S`` is the
  design storage and ``S - supplied`` stays at ``c2``;
- ``passive_force_scaling`` is passive on every bundled scenario; on wall-contact and the
  three scenarios made for it, a baseline violates;
- the wrappers never make a violating controller worse and report what they spent;
- sensor noise is deterministic for a seed, delay shifts the measurements, the monitor
  never sees either.
"""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import pytest

from amplifier import passivity, scenario as sc
from amplifier.schema import Strict
from amplifier.simulation import SensorModel, simulate
from amplifier.controllers import registry
from amplifier.controllers.base import Measurement

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
BUNDLED = sorted(SCENARIOS.glob("*.yaml"))

NOMINAL = """
name: nominal
description: exact model for the dissipation inequality of passive_force_scaling
actuator:
  heat_transfer: {model: adiabatic}
  friction: {viscous: 0.0, coulomb: 0.0}
  initial: {x: 0.1, v: 0.0, p: 137135.0}
load: {mass: 2.0}
human:
  model: force
  force: {type: sine, amplitude: 8.0, frequency: 1.0, offset: 15.0}
environment:
  - {model: mass, mass: 3.0, gravity: 0.0}
  - {model: spring, stiffness: 1500.0, damping: 0.0, rest: 0.06}
controller: {type: passive_force_scaling, rho: 3.0, virtual_mass: 1.0, tank: false,
             heat_damping: 0.0, valve_damping: 0.0, force_gain: 100.0,
             velocity_coupling: 1.0e4}
simulation: {duration: 1.0, control_rate: 10000.0, output_rate: 1000.0}
"""
"""At rest at t = 0 with Fa = Fa* (Fe = -(rho+1) Fh, e(0) = 0); Fa* stays in 24..67 N."""


def run(s, cfg=None):
    """Simulate ``s`` (with controller ``cfg`` if given) and judge it under its monitor."""
    if cfg is not None:
        s = sc.with_controller(s, cfg)
    tr = simulate(s)
    assert tr.status == "ok", tr.reason
    return tr, passivity.judge(tr, s.monitor.storage, s.monitor.tolerance)


def gains(s) -> dict:
    """``rho`` and ``virtual_mass`` of the scenario's amplifying controller (0 for none)."""
    for cfg in [s.controller, *(s.controllers or ())]:
        if cfg.type in ("force_scaling", "passive_force_scaling", "pi_force"):
            return {"rho": cfg.rho, "virtual_mass": cfg.virtual_mass}
    return {"rho": 0.0, "virtual_mass": 0.0}


def passive_config(s) -> dict:
    """The scenario's ``passive_force_scaling`` entry, else one with the scenario's gains."""
    for cfg in [s.controller, *(s.controllers or ())]:
        if cfg.type == "passive_force_scaling":
            return cfg.model_dump()
    return {"type": "passive_force_scaling", **gains(s)}


# ----------------------------------------------------------------------------- configs


@pytest.mark.parametrize("name", registry.bundled())
def test_every_controller_has_a_strict_config_with_units(name):
    cls = registry.get(name)
    assert cls.name == name and cls.description
    assert issubclass(cls.Config, Strict)
    assert get_args(cls.Config.model_fields["type"].annotation) == (name,)
    def leaves(model, prefix):  # a section's (a Strict model's) own fields, each with its unit
        for field, info in model.model_fields.items():
            if isinstance(info.annotation, type) and issubclass(info.annotation, Strict):
                yield from leaves(info.annotation, f"{prefix}{field}.")
            elif field not in ("type", "inner", "command"):
                yield f"{prefix}{field}", info

    for field, info in leaves(cls.Config, ""):
        extra = info.json_schema_extra or {}
        assert "unit" in extra, f"{name}.{field} has no unit"


@pytest.mark.parametrize("name", ["passive_force_scaling", "pi_force"])
def test_amplifying_controllers_declare_rho_and_virtual_mass(name):
    s = sc.loads(NOMINAL)
    ctl = registry.build(registry.config_model(name).model_validate(
        {"type": name, "rho": 7.0, "virtual_mass": 0.5}), _plant(s))
    assert (ctl.rho, ctl.virtual_mass) == (7.0, 0.5)


def _plant(s, period=1e-3):
    from amplifier import assemble

    return assemble.plant_info(assemble.plant_model(s), period)


@pytest.mark.parametrize("wrapper", ["passivity_observer", "energy_tank"])
def test_wrappers_take_rho_and_virtual_mass_from_inner_and_round_trip(wrapper):
    text = NOMINAL + (f"controllers:\n  - {{type: {wrapper}, inner: {{type: energy_tank, inner: "
                      "{type: pi_force, rho: 6.0, virtual_mass: 2.0}}}\n")
    s = sc.loads(text)
    cfg = s.controllers[0]
    assert cfg.inner.inner.type == "pi_force" and cfg.rho == 6.0 and cfg.virtual_mass == 2.0
    ctl = registry.build(cfg, _plant(s))
    assert (ctl.rho, ctl.virtual_mass) == (6.0, 2.0)
    assert sc.loads(sc.dump(s)) == s
    assert pickle.loads(pickle.dumps(cfg)) == cfg


def test_wrapper_inner_errors_name_the_inner_field():
    base = NOMINAL.replace("controller: {type: passive_force_scaling, rho: 3.0, virtual_mass: 1.0, "
                           "tank: false,\n             heat_damping: 0.0, valve_damping: 0.0, "
                           "force_gain: 100.0,\n             velocity_coupling: 1.0e4}",
                           "controller: {type: energy_tank, inner: INNER}")
    with pytest.raises(sc.ScenarioError, match=r"controller\.inner\.rho: must be >= 0"):
        sc.loads(base.replace("INNER", "{type: force_scaling, rho: -1.0}"))
    with pytest.raises(sc.ScenarioError, match="unknown controller 'force_scalin'"):
        sc.loads(base.replace("INNER", "{type: force_scalin}"))
    with pytest.raises(sc.ScenarioError, match=r"controller\.inner\.bogus: unknown key"):
        sc.loads(base.replace("INNER", "{type: closed, bogus: 1}"))
    with pytest.raises(sc.ScenarioError, match="virtual_mass"):  # ML > 0 seen through the wrapper
        sc.loads(base.replace("INNER", "{type: force_scaling, virtual_mass: -5.0}"))


# ------------------------------------------------------- the passive design, nominal plant


def _s6_books(s, tr):
    """``S6``, the integrated dissipation ``lambda (ML/(Mp beta)) e^2`` and ``e`` (J, J, N)."""
    c = s.controller
    Mp = s.load.mass
    ML = Mp + c.virtual_mass
    Fh, Fe, t = tr["Fh"], tr["Fe"], tr["t"]
    e = tr["Fa"] - (Mp / ML * ((c.rho + 1.0) * Fh + Fe) - Fh - Fe)
    w = ML / (Mp * c.velocity_coupling)
    S6 = 0.5 * ML * tr["v"] ** 2 + 0.5 * w * e ** 2
    D = w * c.force_gain * e ** 2
    diss = np.concatenate([[0.0], np.cumsum(0.5 * (D[1:] + D[:-1]) * np.diff(t))])
    return S6, diss, e


def test_passive_design_dissipation_inequality_on_the_nominal_plant():
    residuals = []
    for rate in (10000.0, 20000.0):
        s = sc.loads(NOMINAL, overrides=[f"simulation.control_rate={rate}"])
        tr, v = run(s)
        assert tr.diagnostics["saturated_fraction"] == 0.0  # the valve never saturates
        S6, diss, e = _s6_books(s, tr)
        supplied = tr["supplied"]
        # dS6/dt <= s: S6 - supplied never rises (up to the hold's second-order error) ...
        assert passivity.max_generation(S6, supplied) < 1e-7
        # ... and the derivation's identity dS6/dt = s - lambda (ML/(Mp beta)) e^2 holds
        residual = np.max(np.abs(S6 - S6[0] + diss - supplied))
        assert diss[-1] > 0.5 and np.max(np.abs(e)) > 5.0  # a real test: e and losses are large
        assert residual < 5e-5 * diss[-1]
        residuals.append(residual)
        assert v.passive and v.main.min_margin >= v.main.c2 - 1e-9
    # the residual is the sample-and-hold error: first order in the control period
    assert residuals[1] < 0.6 * residuals[0]


def test_with_the_tank_the_monitor_storage_is_the_design_storage():
    s = sc.loads(NOMINAL, overrides=["controller.tank=true"])
    tr, v = run(s)
    gap = v.main.S - tr["supplied"]  # S_A - supplied stays at c2 = S_A(0)
    assert np.max(np.abs(gap - v.main.c2)) < 1e-5
    assert v.main.max_generation < 1e-5 and v.passive
    d = tr.diagnostics
    assert d["tank_filled"] > 0.0 and d["tank_spent"] > 0.0
    # the level itself may dip below 0 while the load swings back onto the human (the
    # human-port drain rho Fh v < 0 of docs/controllers.md); the margin never does
    assert v.main.min_margin >= 0.0


# ------------------------------------------------------- verdicts on the bundled scenarios


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_passive_force_scaling_is_passive_on_every_bundled_scenario(path):
    s = sc.load(path)
    tr, v = run(s, passive_config(s))
    assert v.storage == "exergy"
    assert v.passive, f"{path.stem}: min margin {v.main.min_margin:.4g} J"
    assert v.main.max_generation < 0.2  # the monitor's S is the design storage


def test_force_scaling_violation_is_detected_on_wall_contact():
    s = sc.load(SCENARIOS / "wall-contact.yaml")
    tr, v = run(s, {"type": "force_scaling", "rho": 10.0, "virtual_mass": 1.0})
    assert not v.passive and v.main.min_margin < -2.0
    assert v.main.violations and v.main.violations[0]["t_start"] < 0.5
    tr, v = run(s, passive_config(s))
    assert v.passive and v.main.min_margin >= 0.0


def test_both_layers_are_needed_on_wall_contact():
    """The §6 error dynamics alone violate at the stiff contact (saturation and sampling break
    the identity, docs/physics.md §6); with the exergy tank's gate the same servo is passive.
    (The lag damper is off in the servo-only run: on this contact it alone also suffices.)"""
    s = sc.load(SCENARIOS / "wall-contact.yaml")
    base = {"type": "passive_force_scaling", "rho": 10.0, "virtual_mass": 1.0}
    _, servo_only = run(s, {**base, "tank": False, "lag_damping": 0.0})
    _, both = run(s, base)
    assert servo_only.main.min_margin < -1.0
    assert both.passive and both.main.min_margin > servo_only.main.min_margin + 3.0


@pytest.mark.parametrize("name", ["wall-contact", "heavy-mass", "human-lets-go", "slow-control"])
def test_made_for_it_scenarios_separate_the_controllers(name):
    s = sc.load(SCENARIOS / f"{name}.yaml")
    types = [c.type for c in s.controllers]
    assert {"passive_force_scaling", "force_scaling", "pi_force", "passivity_observer",
            "energy_tank"} <= set(types)
    margins = {t: run(s, {"type": t, **gains(s)})[1].main.min_margin
               for t in ("force_scaling", "pi_force")}
    assert min(margins.values()) < -0.1, margins  # at least one baseline violates
    assert s.simulation.duration <= 6.0


# ------------------------------------------------------------------------------ wrappers


WRAPPED = [("wall-contact", "force_scaling"), ("slow-control", "force_scaling"),
           ("human-lets-go", "force_scaling"), ("human-lets-go", "pi_force"),
           ("heavy-mass", "pi_force"), ("slow-control", "pi_force")]


@pytest.mark.parametrize("wrapper", ["passivity_observer", "energy_tank"])
@pytest.mark.parametrize("name,inner", WRAPPED, ids=[f"{a}-{b}" for a, b in WRAPPED])
def test_wrappers_never_make_a_violating_controller_worse(wrapper, name, inner):
    s = sc.load(SCENARIOS / f"{name}.yaml")
    inner_cfg = {"type": inner, **gains(s)}
    _, bare = run(s, inner_cfg)
    assert not bare.passive  # the cases where the wrapper has something to do
    tr, wrapped = run(s, {"type": wrapper, "inner": inner_cfg})
    assert wrapped.main.min_margin >= bare.main.min_margin - 1e-3
    d = tr.diagnostics
    if wrapper == "passivity_observer":
        assert d["pc_active_fraction"] > 0.0
        assert d["pc_energy"] > 0.0 or d["pc_vent_fraction"] > 0.0
    else:
        assert d["tank_spent"] > 0.0 and d["tank_filled"] > 0.0
        assert d["tank_throttled_fraction"] > 0.0
    if inner == "pi_force":  # the inner controller's own numbers come along, prefixed
        assert d["inner_overridden_fraction"] > 0.0 or wrapper == "passivity_observer"


def test_energy_tank_does_not_make_pi_force_worse_on_wall_contact():
    """The PI's limit cycle at the bottom of the stroke spends the tank on fills whose
    exergy comes back out through the human port, counted rho+1 times in ``s``: the gate's
    cost factor (``safety``, 60) limits what the tank pays for them (docs/controllers.md)."""
    s = sc.load(SCENARIOS / "wall-contact.yaml")
    inner = {"type": "pi_force", **gains(s)}
    _, bare = run(s, inner)
    _, wrapped = run(s, {"type": "energy_tank", "inner": inner})
    assert wrapped.main.min_margin >= bare.main.min_margin - 1e-3


def test_passivity_observer_damps_a_force_reference_and_vents_otherwise():
    s = sc.load(SCENARIOS / "human-lets-go.yaml")
    tr, _ = run(s, {"type": "passivity_observer", "inner": {"type": "force_scaling", "rho": 5.0}})
    assert tr.diagnostics["pc_energy"] > 0.0 and tr.diagnostics["pc_vent_fraction"] == 0.0
    assert tr.diagnostics["c2_estimate"] == pytest.approx(0.0, abs=1e-9)
    ol = {"type": "open_loop", "command": {"type": "step", "before": 1.0, "after": 0.0,
                                           "time": 0.1}}
    tr, _ = run(s, {"type": "passivity_observer", "inner": ol})
    assert tr.diagnostics["pc_vent_fraction"] > 0.0 and tr.diagnostics["pc_energy"] == 0.0


# ------------------------------------------------------------------------------ sensors


NOISY = ["sensors.noise.Fh=0.5", "sensors.noise.Fe=0.5", "sensors.noise.p=100",
         "sensors.noise.v=0.001", "sensors.noise.x=1e-5", "sensors.noise.T=0.1",
         "sensors.delay=0.002", "simulation.duration=0.6"]


def test_noise_is_deterministic_for_a_seed_and_the_monitor_uses_true_signals():
    s = sc.load(SCENARIOS / "wall-contact.yaml", NOISY + ["sensors.seed=7"])
    cfg = {"type": "passive_force_scaling", "rho": 10.0, "virtual_mass": 1.0}
    a, va = run(s, cfg)
    b, vb = run(s, cfg)
    for col in ("x", "p", "u", "supplied", "S_controller"):
        np.testing.assert_array_equal(a[col], b[col])
    other = sc.load(SCENARIOS / "wall-contact.yaml", NOISY + ["sensors.seed=8"])
    c, _ = run(other, cfg)
    assert not np.array_equal(a["u"], c["u"])
    ideal, vi = run(sc.load(SCENARIOS / "wall-contact.yaml", ["simulation.duration=0.6"]), cfg)
    assert not np.array_equal(a["u"], ideal["u"])
    assert va.main.c2 == pytest.approx(vi.main.c2, abs=1e-12)  # noise never enters c2
    assert a["x"][0] == ideal["x"][0]  # the recorded (true) state is not the noisy one


def test_sensor_model_delays_adds_noise_and_drops_temperature():
    s = sc.loads(NOMINAL, overrides=["sensors.delay=0.0025", "sensors.noise.p=10.0",
                                     "sensors.temperature_measured=false"])
    sensors = SensorModel(s.sensors, 1e-3)
    assert sensors.n_delay == 2 or sensors.n_delay == 3  # 2.5 periods, rounded
    ms = [Measurement(t=0.001 * k, x=0.1 + k, v=0.0, p=1e5, T=300.0, Fh=float(k), Fe=0.0)
          for k in range(6)]
    out = [sensors(m) for m in ms]
    n = sensors.n_delay
    assert [o.Fh for o in out] == [0.0] * (n + 1) + [float(k) for k in range(1, 6 - n)]
    assert all(o.t == m.t for o, m in zip(out, ms))  # the controller's clock is not delayed
    assert all(math.isnan(o.T) for o in out)
    assert any(o.p != 1e5 for o in out)
    assert SensorModel(sc.loads(NOMINAL).sensors, 1e-3).ideal


def test_controllers_run_without_a_temperature_sensor():
    s = sc.load(SCENARIOS / "paper-sinusoid.yaml",
                ["sensors.temperature_measured=false", "simulation.duration=0.5"])
    for cfg in ({"type": "passive_force_scaling", "rho": 4.0, "virtual_mass": 1.0},
                {"type": "force_scaling", "rho": 4.0, "virtual_mass": 1.0},
                {"type": "energy_tank", "inner": {"type": "pi_force", "rho": 4.0}}):
        tr, v = run(s, cfg)
        assert np.all(np.isfinite(tr["u"]))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("name", ["wall-contact", "paper-sinusoid", "heavy-mass", "human-lets-go"])
def test_passive_with_noisy_delayed_sensors_and_a_filtered_feedforward(name, seed):
    """Sensor noise (0.5 N on the forces, 100 Pa, 1 mm/s, 10 um, 0.1 K) and a 1 ms delay:
    with the feed-forward filtered over 5 ms the verdict stays passive."""
    s = sc.load(SCENARIOS / f"{name}.yaml", NOISY[:-2] + ["sensors.delay=0.001",
                                                           f"sensors.seed={seed}"])
    cfg = {**passive_config(s), "feedforward_filter": 0.005}
    _, v = run(s, cfg)
    assert v.passive, f"{name} seed {seed}: min margin {v.main.min_margin:.4g} J"

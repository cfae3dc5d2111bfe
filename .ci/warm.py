"""Compile every bundled controller's law on both actuators into the compile cache of the
running interpreter's libraries (``$NUMBA_CACHE_DIR``): ``.ci/run`` runs it for the
oldest-versions venv beside the wheel test, so that pass's two workers do not each compile
the core cold. Short runs; what they say is not checked here (the suite does that)."""

import amplifier
from amplifier import scenario

INNER = {"type": "passive_force_scaling", "rho": 3.0}
CONTROLLERS = [{"type": name} for name in ("force_scaling", "passive_force_scaling", "pi_force",
                                            "closed")]
CONTROLLERS.append({"type": "open_loop", "command": {"type": "constant", "value": 0.1}})
CONTROLLERS += [{"type": wrapper, "inner": INNER} for wrapper in ("energy_tank", "passivity_observer")]
for name in ("paper-sinusoid", "push-pull"):
    s = amplifier.load(name, {"simulation.duration": 0.02})
    for config in CONTROLLERS:
        amplifier.simulate(scenario.with_controller(s, config))

# slow-control: the wall-contact task (a 10 kg load pushed into a wall on every upstroke,
# rho = 10) run by a controller sampled at 150 Hz, as on a small microcontroller, against
# a softer 1e5 N/m surface. One hold interval (6.7 ms) is long against the contact
# (sqrt(k/M) ~ 90 /s) and the pressure servo: the held valve command overshoots, the
# feed-forward lags, and a force-scaling amplifier feeds energy into the contact on every
# bounce (docs/physics.md §6: "sample-and-hold on a stiff contact"). The energy books of a
# passive controller are kept from the same 150 Hz samples.
# The initial state is the static equilibrium for rho = 10: Fa = 10/11 M g, Fh = M g / 11.
name: slow-control
description: The wall-contact task with a 150 Hz controller and a 1e5 N/m surface.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.097770, v: 0.0, p: 172293.0}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 4000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment:
  - {model: mass, mass: 10.0, gravity: 9.81}
  - {model: wall, position: 0.13, stiffness: 1.0e5, damping: 200.0}
controller: {type: passive_force_scaling, rho: 10.0, virtual_mass: 1.0}
controllers:
  - {type: passive_force_scaling, rho: 10.0, virtual_mass: 1.0}
  - {type: force_scaling, rho: 10.0, virtual_mass: 1.0}
  - {type: pi_force, rho: 10.0, virtual_mass: 1.0}
  - {type: passivity_observer, inner: {type: force_scaling, rho: 10.0, virtual_mass: 1.0}}
  - {type: energy_tank, inner: {type: force_scaling, rho: 10.0, virtual_mass: 1.0}}
simulation: {duration: 4.0, control_rate: 150.0}

# wall-contact: the human carries a 10 kg load (rho = 10) and presses it into a stiff wall.
# The motion target (0.10 m +- 5 cm at 0.5 Hz) passes the wall at x = 0.13 m, so on every
# upstroke the load hits a 1e6 N/m wall (damping 200 N s/m) and the human, arm stiffened
# to 4000 N/m, keeps pushing into it. The run starts at rest at the static equilibrium for
# rho = 10 (Fa = 10/11 M g, Fh = M g / 11) while the target already moves, so the first
# upstroke is a jolt followed by the first impact: there the plain force-scaling servo,
# its valve chattering between its limits, lets the wall and the human take about 4 J more
# than the machine held (violation from 0.11 s to 1.0 s). Later contacts repeat the
# episode (see max_generation), but by then the human's accumulated work keeps the
# integral of the supply rate above -c2. Stiff contact is where servo lag, saturation and
# sample-and-hold break passivity: the scenario for comparing controllers.
name: wall-contact
description: A carried load pushed into a stiff wall on every upstroke.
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
  - {model: wall, position: 0.13, stiffness: 1.0e6, damping: 200.0}
controller: {type: force_scaling, rho: 10.0, virtual_mass: 1.0}
controllers:
  - {type: passive_force_scaling, rho: 10.0, virtual_mass: 1.0}
  - {type: force_scaling, rho: 10.0, virtual_mass: 1.0}
  - {type: pi_force, rho: 10.0, virtual_mass: 1.0}
  - {type: passivity_observer, inner: {type: force_scaling, rho: 10.0, virtual_mass: 1.0}}
  - {type: energy_tank, inner: {type: force_scaling, rho: 10.0, virtual_mass: 1.0}}
  - {type: closed}
simulation: {duration: 6.0}

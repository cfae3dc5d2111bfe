# hot-supply: the paper's lifting task fed with hot gas (400 K supply, ambient 293 K), the
# case of hot-gas and chemo-fluidic actuators that motivates the paper. The chamber runs
# well above ambient, the wall cools it (K = 0.5 W/K) and heat transfer destroys more
# exergy than with cold air; the exergy storage accounts for the heat, adiabatic storage
# does not.
name: hot-supply
description: The lifting task with a 400 K supply; heat transfer cools the chamber.
supply: {p: 6.0e5, T: 400.0}
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.090190, v: 0.15708, p: 163777.0}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 2000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment:
  - {model: mass, mass: 10.0, gravity: 9.81}
controller: {type: force_scaling, rho: 4.0, virtual_mass: 1.0}
simulation: {duration: 10.0}

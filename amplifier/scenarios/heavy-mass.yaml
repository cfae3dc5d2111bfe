# heavy-mass: a 40 kg load lifted by a big, slowly fed cylinder. The human (a stiff
# 3000 N/m arm) moves it 3 cm up and down at 1 Hz with rho = 10, so the machine carries
# 10/11 of the weight. The 63 mm bore holds the load at about 2.2 bar, but the valve is the
# same small 2 mm^2 valve as in the paper's task, so the pressure loop is slow. Through
# the amplifier the arm's stiffness acts rho + 1 = 11 times on the 42 kg: the locked system
# rings near 4.5 Hz, right where the slow pressure loop has little phase left. A PI force
# loop with the gains that suit the paper's task falls into a 3 Hz limit cycle with the
# valve saturated 95 % of the time and draws far more than c2 out of the amplifier; the
# model-based controllers (flow inversion) stay within the energy they are given.
# The initial state is the static equilibrium: Fa = rho/(rho+1) M g, Fh = M g/(rho+1).
name: heavy-mass
description: A 40 kg load on a 63 mm bore fed by a small valve, lifted at 1 Hz with rho = 10.
actuator:
  bore: 0.063
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.091248, v: 0.0, p: 215762.0}
valve: {model: orifice, Cf: 0.8, area_max: 2.0e-6}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 3000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.03, frequency: 1.0, offset: 0.1}
environment:
  - {model: mass, mass: 40.0, gravity: 9.81}
controller: {type: passive_force_scaling, rho: 10.0, virtual_mass: 0.0}
controllers:
  - {type: passive_force_scaling, rho: 10.0, virtual_mass: 0.0}
  - {type: force_scaling, rho: 10.0, virtual_mass: 0.0}
  - {type: pi_force, rho: 10.0, virtual_mass: 0.0}
  - {type: passivity_observer, inner: {type: pi_force, rho: 10.0, virtual_mass: 0.0}}
  - {type: energy_tank, inner: {type: pi_force, rho: 10.0, virtual_mass: 0.0}}
simulation: {duration: 5.0}

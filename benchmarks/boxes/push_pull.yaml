# Campaign box "push_pull" (benchmarks/campaign.py): an impedance human moves a cart without
# gravity back and forth (5 cm about the middle of the stroke) through a double-acting
# amplifier, one 5/3 valve; the human force changes sign on every stroke. The campaign
# overrides rho, the control rate, the spool lag, the cart's mass, the arm stiffness and the
# motion frequency. The chambers start in force balance (p A1 = p_rod A2 + patm Ar).
name: box-push-pull
description: A cart without gravity pushed and pulled through a double-acting amplifier.
actuator:
  type: double_acting
  bore: 0.04
  rod_diameter: 0.016
  dead_length: 0.01
  dead_length_rod: 0.01
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.1, v: 0.0, p: 2.0e5, p_rod: 218790.0}
valve: {model: orifice, configuration: five_three, area_max: 3.0e-6, time_constant: 0.0}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 2000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment:
  - {model: mass, mass: 10.0, gravity: 0.0}
controller: {type: force_scaling, rho: 4.0}
simulation: {duration: 3.0}

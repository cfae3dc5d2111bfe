# push-pull: a 10 kg cart on rails (no gravity, no preload) moved back and forth by the
# human through a rho = 4 double-acting amplifier (docs/physics.md §10). The human's force
# changes sign on every stroke, which a single chamber cannot amplify (it only pushes, §9):
# here one 5/3 valve fills the cap side and vents the rod side to push, and the reverse to
# pull and to brake the cart it drove. The run starts with the two chambers in force
# balance (p A1 = p_rod A2 + patm Ar). A single-acting task turned double-acting by one
# option: hpa compare human-lets-go --set actuator.type=double_acting (docs/reference.md).
name: push-pull
description: A cart without gravity pushed and pulled through a double-acting amplifier (rho = 4); the human force changes sign.
actuator:
  type: double_acting
  bore: 0.04
  rod_diameter: 0.016
  dead_length: 0.01
  dead_length_rod: 0.01
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.1, v: 0.0, p: 2.0e5, p_rod: 218790.0}
valve: {model: orifice, configuration: five_three, area_max: 3.0e-6}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 2000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment: {model: mass, mass: 10.0, gravity: 0.0}
controller: {type: force_scaling, rho: 4.0, virtual_mass: 0.0}
controllers:
  - {type: force_scaling, rho: 4.0, virtual_mass: 0.0}
  - {type: pi_force, rho: 4.0, virtual_mass: 0.0}
  - {type: closed}
simulation: {duration: 4.0}

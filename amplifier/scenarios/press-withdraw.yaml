# press-withdraw: the human presses a 5 kg tool into a stiff surface (1e5 N/m at x = 0.13 m,
# damping 200 N s/m) and pulls it back out, through a rho = 4 double-acting amplifier
# (docs/physics.md §10). The motion target (0.10 m +- 5 cm at 0.5 Hz) lies 2 cm inside the
# surface at the top of each stroke, so the human's arm (3000 N/m) pushes into it; on the
# way back the actuator must pull the tool off and stop it, which only the rod side can do
# without gravity. No gravity, no preload: the force changes sign on every stroke.
name: press-withdraw
description: A tool pressed into a stiff surface and pulled back out through a double-acting amplifier (rho = 4).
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
  stiffness: 3000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment:
  - {model: mass, mass: 5.0, gravity: 0.0}
  - {model: wall, position: 0.13, stiffness: 1.0e5, damping: 200.0}
controller: {type: force_scaling, rho: 4.0, virtual_mass: 0.0}
controllers:
  - {type: force_scaling, rho: 4.0, virtual_mass: 0.0}
  - {type: pi_force, rho: 4.0, virtual_mass: 0.0}
  - {type: closed}
simulation: {duration: 4.0}

# gas-spring: the valve stays shut and the chamber is a gas spring (rho = 0). The human
# pushes the piston in (-x) with a force swinging between 20 N and 100 N at 1 Hz; the air is compressed
# and expands, exchanging heat with the wall through the wall-area model (h = 20 W/(m^2 K),
# so Kh grows with the chamber). With no valve flow, the exergy can only fall by the heat
# and friction it loses: the books of docs/physics.md §8 with one port shut.
name: gas-spring
description: Valve shut; the chamber is a gas spring pushed by a sinusoidal human force.
actuator:
  heat_transfer: {model: wall, h: 20.0}
  friction: {viscous: 5.0, coulomb: 1.0}
  initial: {x: 0.1, v: 0.0, p: 1.5e5}
load: {mass: 2.0}
human:
  model: force
  force: {type: sine, amplitude: 40.0, frequency: 1.0, offset: -60.0}
environment: {model: free}
controller: {type: closed}
simulation: {duration: 5.0}

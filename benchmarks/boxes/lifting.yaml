# Campaign box "lifting" (benchmarks/campaign.py): an impedance human lifts and lowers a
# load under gravity (3 cm about the rest position), no contact. The campaign overrides
# rho, the control rate, the spool lag, the load, the arm stiffness, the motion frequency
# and the initial equilibrium (x, p, motion offset).
# The base starts at the static equilibrium of whatever load, arm and rho it runs with
# (actuator.initial.p and human.motion.offset: equilibrium, docs/reference.md), so that
# `hpa worst --vary environment.0.mass=...` searches from the variants' own balance.
name: box-lifting
description: A load lifted and lowered through the amplifier, no contact.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.08, v: 0.0, p: equilibrium}   # Fa = rho/(rho+1) of the load at rest
valve: {model: orifice, Cf: 0.8, area_max: 2.0e-6, time_constant: 0.0}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 2000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.03, frequency: 0.5, offset: equilibrium}
environment:
  - {model: mass, mass: 10.0, gravity: 9.81}
controller: {type: force_scaling, rho: 10.0}
simulation: {duration: 3.0}

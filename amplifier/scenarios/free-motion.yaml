# free-motion: the human moves the bare handle (no load, no environment) back and forth.
# A single chamber can only push (docs/physics.md §5, §9): on the push strokes the amplifier
# adds rho times the human's force; on the return strokes the wanted force is negative,
# the controller vents towards atmospheric pressure and the human pulls the piston back
# alone. A check of how the amplifier behaves when the force it is asked for cannot be
# reached.
name: free-motion
description: Bare handle moved by the human; push strokes amplified, returns vented.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.1, v: 0.0, p: 101325.0}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 1000.0
  damping: 40.0
  motion: {type: sine, amplitude: 0.04, frequency: 0.5, offset: 0.1}
environment: {model: free}
controller: {type: force_scaling, rho: 3.0, virtual_mass: 0.0}
simulation: {duration: 6.0}

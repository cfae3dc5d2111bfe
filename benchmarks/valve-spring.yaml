# valve-spring: the valve driven open loop by a 1 Hz sine against a spring (no human force),
# with continuous control (control_rate: null): the command is a function of time, so it is
# evaluated inside the right-hand side and the integrator steps freely between output
# samples (docs/physics.md §9). The continuous-control benchmark of benchmarks/bench.py.
name: valve-spring
description: Open-loop sine valve command against a spring, continuous control.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 1.5e5}
load: {mass: 2.0}
human:
  model: force
  force: {type: constant, value: 0.0}
environment: {model: spring, stiffness: 20000.0, damping: 20.0, rest: 0.1}
controller:
  type: open_loop
  command: {type: sine, amplitude: 0.2, frequency: 1.0, offset: 0.0}
simulation: {duration: 30.0, output_rate: 100.0, control_rate: null, rtol: 1.0e-6}

# paper-sinusoid: the founding paper's task (Durbha & Li 2012, Figures 6 and 7).
# A human lifts a 10 kg load with the amplifier (rho = 4, so the machine carries 4/5 of the
# weight), moving it up and down sinusoidally (5 cm, 0.5 Hz) through an impedance (a
# 2000 N/m, 50 N s/m "hand" tracking the motion). The chamber exchanges heat with the wall
# (K = 0.5 W/K), so its temperature swings around ambient (Figure 6) while the exergy
# storage stays above the adiabatic storage, both positive (Figure 7).
# Gravity on the load gives the bias a single-acting cylinder needs (docs/physics.md §9): the
# human's force stays positive, so every stroke can be amplified.
# The initial state is the static equilibrium, Fa = rho/(rho+1) M g and Fh = M g/(rho+1),
# moving with the target at 0.157 m/s (amplitude times 2 pi f) so the start has no transient.
name: paper-sinusoid
description: >
  The paper's sinusoidal task: a human lifts a 10 kg load through a rho = 4 amplifier with
  finite heat transfer; temperature swings around ambient, exergy above adiabatic storage.
ambient: {p: 101325.0, T: 293.15}
supply: {p: 6.0e5, T: 293.15}
actuator:
  bore: 0.04
  stroke: 0.2
  dead_length: 0.01
  heat_transfer: {model: conductive, K: 0.5}
  friction: {viscous: 5.0, coulomb: 0.0}
  initial: {x: 0.090190, v: 0.15708, p: 163777.0}
valve: {model: orifice, Cf: 0.8, area_max: 2.0e-6}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 2000.0
  damping: 50.0
  motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}
environment:
  - {model: mass, mass: 10.0, gravity: 9.81}
controller: {type: force_scaling, rho: 4.0, virtual_mass: 1.0}
controllers:
  - {type: force_scaling, rho: 4.0, virtual_mass: 1.0}
  - {type: closed}
simulation: {duration: 10.0, output_rate: 1000.0, control_rate: 1000.0}
monitor: {storage: exergy, tolerance: 1.0e-6}

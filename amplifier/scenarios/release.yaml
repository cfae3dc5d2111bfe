# release: the double-acting counterpart of human-lets-go. The human shoves a 10 kg cart
# (on a 1000 N/m return spring) with 15 N through a rho = 5 double-acting amplifier and
# lets go after 0.15 s while the cart is still accelerating. Both chambers start at
# atmospheric pressure and ambient temperature, the joint dead state of docs/physics.md
# §10, so c2 = 0: the amplifier may never give back more than it was given. When the human
# lets go the wanted force drops to zero at once; the cap-side air keeps pushing while the
# valves vent it, but unlike the single chamber the rod side can be filled, which brakes
# the cart. Two 3-way valves: force_scaling holds the pressure sum at its start and servoes
# each chamber to its own reference (docs/controllers.md); pi_force gives the rod side -u.
name: release
description: A cart shoved through a double-acting amplifier and let go mid-stroke; the rod side can brake what the cap side drove (c2 = 0).
actuator:
  type: double_acting
  bore: 0.04
  rod_diameter: 0.016
  dead_length: 0.01
  dead_length_rod: 0.01
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 101325.0, p_rod: 101325.0}
valve: {model: orifice, configuration: dual_three_way, area_max: 2.0e-6}
load: {mass: 2.0}
human:
  model: force
  force: {type: step, before: 15.0, after: 0.0, time: 0.15}
environment:
  - {model: mass, mass: 10.0, gravity: 0.0}
  - {model: spring, stiffness: 1000.0, damping: 0.0, rest: 0.05}
controller: {type: force_scaling, rho: 5.0, virtual_mass: 0.0}
controllers:
  - {type: force_scaling, rho: 5.0, virtual_mass: 0.0}
  - {type: pi_force, rho: 5.0, virtual_mass: 0.0}
  - {type: closed}
simulation: {duration: 3.0}

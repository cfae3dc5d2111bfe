# human-lets-go: the human shoves a 10 kg cart (on a 1000 N/m return spring) with 15 N
# through a rho = 5 amplifier, and lets go after 0.15 s while the cart is still
# accelerating. The chamber starts at atmospheric pressure, so c2 = 0: the amplifier may
# never give back more than it was given. When the human lets go, the wanted actuator
# force drops to zero at once, but the air already in the chamber keeps pushing while the
# valve vents it: the cart is thrown further than the human's (amplified) push paid for,
# and the spring and the cart carry that energy away. The human force is prescribed, so
# nothing damps the cart after the release but friction.
name: human-lets-go
description: A cart shoved through the amplifier and let go mid-stroke; the chamber air keeps pushing.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 101325.0}
load: {mass: 2.0}
human:
  model: force
  force: {type: step, before: 15.0, after: 0.0, time: 0.15}
environment:
  - {model: mass, mass: 10.0, gravity: 0.0}
  - {model: spring, stiffness: 1000.0, damping: 0.0, rest: 0.05}
controller: {type: passive_force_scaling, rho: 5.0, virtual_mass: 0.0}
controllers:
  - {type: passive_force_scaling, rho: 5.0, virtual_mass: 0.0}
  - {type: force_scaling, rho: 5.0, virtual_mass: 0.0}
  - {type: pi_force, rho: 5.0, virtual_mass: 0.0}
  - {type: passivity_observer, inner: {type: force_scaling, rho: 5.0, virtual_mass: 0.0}}
  - {type: energy_tank, inner: {type: force_scaling, rho: 5.0, virtual_mass: 0.0}}
simulation: {duration: 3.0}

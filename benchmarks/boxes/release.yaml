# Campaign box "release" (benchmarks/campaign.py): a prescribed push on a cart on a return
# spring, let go after 0.15 s while the cart still accelerates; the chamber starts at
# atmospheric pressure (c2 = 0). The campaign overrides rho, the control rate, the spool
# lag, the cart's mass, the spring stiffness and the push.
name: box-release
description: A cart shoved through the amplifier and let go mid-stroke.
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 101325.0}
valve: {model: orifice, Cf: 0.8, area_max: 2.0e-6, time_constant: 0.0}
load: {mass: 2.0}
human:
  model: force
  force: {type: step, before: 15.0, after: 0.0, time: 0.15}
environment:
  - {model: mass, mass: 10.0, gravity: 0.0}
  - {model: spring, stiffness: 1000.0, damping: 0.0, rest: 0.05}
controller: {type: force_scaling, rho: 5.0}
simulation: {duration: 3.0}

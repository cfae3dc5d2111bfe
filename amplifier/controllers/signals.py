"""What a controller law reads and writes at a control sample, as flat arrays.

A controller's law may be written as functions over flat float arrays (its numbers ``k``,
its state ``st``, the measurement ``m`` and the command ``cmd``), so that the one loop can
run it compiled on either actuator. The two arrays it exchanges with the loop are declared
once here, as tables (:class:`amplifier.layout.Layout`): the index constants below are
plain ints, which numba folds into compiled code.

- :data:`MEASUREMENT`: what the sensors read (after the scenario's ``sensors`` model);
  entries that do not exist on the actuator, or that are not measured, are ``nan``.
- :data:`COMMAND`: the valve commands the law returns, by name (docs/physics.md §3, §10):
  ``u`` for the one 3-way valve of a single chamber or the one 5/3 spool, and with
  ``dual_three_way`` valves ``u`` for the cap side and ``u2`` for the rod side.
"""

from __future__ import annotations

from amplifier.layout import Layout

MEASUREMENT = Layout("measurement")
M_T = MEASUREMENT.add("t", "s", "time of the control sample")
M_X = MEASUREMENT.add("x", "m", "piston position (§5)")
M_V = MEASUREMENT.add("v", "m/s", "piston velocity (§5)")
M_P = MEASUREMENT.add("p", "Pa", "cap-side chamber pressure, absolute (§4)")
M_TEMP = MEASUREMENT.add("T", "K", "cap-side chamber temperature; nan when not measured (§4)")
M_FH = MEASUREMENT.add("Fh", "N", "human force on the machine, +x positive (§5)")
M_FE = MEASUREMENT.add("Fe", "N", "environment force on the machine, +x positive (§5)")
M_P2 = MEASUREMENT.add("p2", "Pa", "rod-side chamber pressure (§10); nan on a single chamber")
M_TEMP2 = MEASUREMENT.add("T2", "K", "rod-side chamber temperature (§10); nan when not "
                          "measured or on a single chamber")
MEASUREMENT.freeze()
N_MEASUREMENT = MEASUREMENT.count

COMMAND = Layout("command")
C_U = COMMAND.add("u", "1", "valve command -1..1: the 3-way valve of a single chamber, the "
                  "5/3 spool, or the cap side's 3-way valve of dual_three_way (§3, §10)")
C_U2 = COMMAND.add("u2", "1", "rod-side 3-way valve command -1..1 of dual_three_way (§10); "
                   "ignored by the other valves")
COMMAND.freeze()
N_COMMAND = COMMAND.count

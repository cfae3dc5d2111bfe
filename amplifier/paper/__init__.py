"""Reproductions of Durbha & Li (ASME DSCC 2012): Theorem 1 and the paper's figures.

- :mod:`amplifier.paper.optimal`: Theorem 1 (the exergy is the maximal work of a closed
  chamber) checked by numerical optimal control, and the processes of Propositions 2, 3.
- :mod:`amplifier.paper.figures`: Figures 3-7 and the Theorem-1 table, ``make_all``.
- :mod:`amplifier.cli.paper`: ``hpa paper --out DIR [--fast]``.
"""

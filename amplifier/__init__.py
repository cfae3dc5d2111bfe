"""amplifier: a simulator for passivity-controlled pneumatic human power amplifiers.

The equations live in ``amplifier.physics`` (PHYSICS.md of the project), the pipeline is
``scenario -> simulate -> passivity -> report``; ``hpa`` is the command line.
"""

__version__ = "0.1.0"

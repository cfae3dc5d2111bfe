"""``admittance``: admittance control for the amplifier simulator, as a controller plug-in.

Installed (``pip install ./examples/admittance``), the entry point of its
``pyproject.toml`` makes ``admittance`` a controller of every ``hpa`` command and scenario;
:mod:`amplifier_admittance.law` is the law, :mod:`amplifier_admittance.controller` the
class that declares it.
"""

from amplifier_admittance.controller import Admittance, AdmittanceConfig

__all__ = ["Admittance", "AdmittanceConfig"]

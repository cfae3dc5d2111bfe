"""The campaign's boxes for tests: benchmarks/campaign.py as a module and hypothesis
strategies over its boxes (shared by the test files that draw campaign variants)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]


def load_campaign():
    """benchmarks/campaign.py as a module (benchmarks/ is not a package)."""
    name = "benchmarks_campaign"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / "campaign.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up while the class is built
    spec.loader.exec_module(mod)
    return mod


def box_param(box: str, key: str, max_lag: float | None = None):
    """Hypothesis strategy for one parameter of ``box`` (log-uniform where it spans decades;
    a spool lag is 0 or at least 10 us, below which the solver, not the verdict, fails;
    ``max_lag`` s caps the spool lag's range)."""
    r = load_campaign().BOXES[box][key]
    if r.lo == r.hi:
        return st.just(r.lo)
    if key == "lag":
        hi = r.hi if max_lag is None else min(r.hi, max_lag)
        if r.lo == 0.0:
            return st.one_of(st.just(0.0), st.floats(1e-5, hi))
        return st.floats(r.lo, hi)
    if r.log:
        return st.floats(math.log(r.lo), math.log(r.hi)).map(math.exp)
    return st.floats(r.lo, r.hi)


def box_variants(box: str, max_lag: float | None = None):
    """Hypothesis strategy: a parameter dict drawn from ``box``'s ranges (the spool lag at
    most ``max_lag`` s)."""
    return st.fixed_dictionaries({k: box_param(box, k, max_lag)
                                  for k in load_campaign().BOXES[box]})

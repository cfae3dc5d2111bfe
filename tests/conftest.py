"""Test configuration: the ``--slow`` option, hypothesis profiles and the ``slow`` marker.

The default hypothesis profile is ``ci`` (60 examples, no deadline); ``--slow`` selects the
``slow`` profile (1000 examples) and runs the tests marked ``slow``, which are skipped
otherwise.
"""

from __future__ import annotations

import pytest
from hypothesis import settings

settings.register_profile("ci", max_examples=60, deadline=None)
settings.register_profile("slow", max_examples=1000, deadline=None)
settings.load_profile("ci")


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="run tests marked slow and use the 'slow' hypothesis profile")


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: longer simulations and property budgets (run with --slow)")
    settings.load_profile("slow" if config.getoption("--slow") else "ci")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)

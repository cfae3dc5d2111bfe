"""Test configuration: the ``--slow`` and ``--wheel`` options, hypothesis profiles and the
``slow`` and ``wheel`` markers.

The default hypothesis profile is ``ci`` (60 examples, no deadline); ``--slow`` selects the
``slow`` profile (1000 examples) and runs the tests marked ``slow``, which are skipped
otherwise. ``--wheel`` runs the tests marked ``wheel`` (build the wheel, install it in a
fresh venv, run ``hpa`` there; ``.ci/run`` runs them), skipped otherwise.

Ctrl-C is part of what the suite tests (exit code 130, what is written), so a session
started with SIGINT ignored, as a background job of a shell without job control or under
``nohup`` is, gets Python's default SIGINT handler back (:func:`restore_sigint`): its
in-process tests would see no ``KeyboardInterrupt``, and the commands it starts would
inherit the ignored signal and finish as if never interrupted. ``hpa`` itself keeps an
ignored SIGINT ignored, as a command should.
"""

from __future__ import annotations

import signal

import pytest
from hypothesis import settings

settings.register_profile("ci", max_examples=60, deadline=None)
settings.register_profile("slow", max_examples=1000, deadline=None)
settings.load_profile("ci")


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="run tests marked slow and use the 'slow' hypothesis profile")
    parser.addoption("--wheel", action="store_true", default=False,
                     help="run tests marked wheel (build and install the wheel in a temporary venv)")


def restore_sigint() -> None:
    """Python's default SIGINT handler (``KeyboardInterrupt``) where the session started
    with SIGINT ignored; the subprocesses the tests start then get the default too."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_configure(config):
    restore_sigint()
    config.addinivalue_line(
        "markers", "slow: longer simulations and property budgets (run with --slow)")
    config.addinivalue_line(
        "markers", "wheel: builds the wheel and runs hpa from a fresh venv (run with --wheel)")
    settings.load_profile("slow" if config.getoption("--slow") else "ci")


def pytest_collection_modifyitems(config, items):
    if not config.getoption("--wheel"):
        skip_wheel = pytest.mark.skip(reason="wheel: run with --wheel")
        for item in items:
            if "wheel" in item.keywords:
                item.add_marker(skip_wheel)
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)

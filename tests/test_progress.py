"""The one progress display (:mod:`amplifier.progress`): off a terminal at most a line every
few seconds, a rate measured over real work (none from a first burst), an ETA from it,
counts that name their unit, and a final line."""

from __future__ import annotations

import io
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import progress


class Clock:
    """A fake ``time.perf_counter``, s."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", c)
    return c


def _lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_a_first_burst_gives_no_rate_and_then_the_true_one(clock):
    """A 40000-run sweep whose first run arrives after 0.14 s shows no rate nor ETA for it,
    and once runs arrive at 333 per s the line says so, with the time left from it."""
    out = io.StringIO()
    bar = progress.Progress("sweep", total=40000, unit="runs", stream=out)
    clock.now += 0.14
    bar.update()
    assert _lines(out)[-1].startswith("sweep: 1/40000 runs (0%), ? runs/s, ETA ?")
    for _ in range(3000):  # 9 s at 333 runs/s
        clock.now += 0.003
        bar.update()
    line = _lines(out)[-1]
    rate = float(re.search(r"([\d.]+) runs/s", line).group(1))
    assert rate == pytest.approx(333.3, rel=0.05)
    done = int(re.search(r"sweep: (\d+)/40000", line).group(1))
    eta = re.search(r"ETA (\d+):(\d\d)", line)
    left = int(eta.group(1)) * 60 + int(eta.group(2))
    assert left == pytest.approx((40000 - done) / 333.3, rel=0.06)


@settings(max_examples=30, deadline=None)
@given(steps=st.lists(st.floats(0.0, 2.0), min_size=1, max_size=300))
def test_off_a_terminal_at_most_a_line_every_few_seconds(steps):
    """Whatever the spacing of the updates: the first step at once, then lines at least
    :data:`LINE_INTERVAL` s apart, and the final line."""
    c = Clock()
    real = progress.time.perf_counter
    progress.time.perf_counter = c
    try:
        out = io.StringIO()
        bar = progress.Progress("worst", total=len(steps), unit="runs", stream=out)
        shown = []
        for dt in steps:
            c.now += dt
            before = len(_lines(out))
            bar.update()
            if len(_lines(out)) > before:
                shown.append(c.now)
        bar.finish()
    finally:
        progress.time.perf_counter = real
    gaps = [b - a for a, b in zip(shown[1:], shown[2:])]
    assert all(g >= progress.LINE_INTERVAL for g in gaps)
    assert shown and shown[0] == 1000.0 + steps[0]  # the first step is shown at once
    assert _lines(out)[-1].startswith(f"worst: {len(steps)}/{len(steps)} runs (100%) done in")
    assert "\r" not in out.getvalue()


def test_on_a_terminal_one_line_rewritten_then_ended(clock):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    out = Tty()
    bar = progress.Progress("hpa", total=10.0, unit="s simulated", stream=out)
    for _ in range(20):
        clock.now += 0.3
        bar.set(bar.count + 0.5)
    bar.done("simulated 10 / 10 s and written in 6.0 s")
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") > 5
    assert "10/10 s simulated (100%)" in text


def test_heartbeat_names_the_stage_and_ends_with_a_final_line(clock):
    out = io.StringIO()
    bar = progress.Progress("hpa paper", stream=out)
    with progress.Heartbeat(bar, "starting", interval=60.0) as beat:
        clock.now += 3.0
        beat.stage("figures 3-4")
    lines = _lines(out)
    assert lines[0].startswith("hpa paper: starting") and "figures 3-4" in lines[1]
    assert lines[-1] == "hpa paper: done in 3.0 s"

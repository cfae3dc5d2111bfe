"""The dynamic gain of the amplification (amplifier.amplification) and its columns in ``hpa
compare``: the sine fit recovers what a synthetic signal holds, the FFT finds its frequency,
and on the bundled paper-sinusoid ``force_scaling`` delivers what the law itself predicts.
"""

from __future__ import annotations

import cmath
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import amplifier
from amplifier import amplification
from amplifier import scenario as sc
from amplifier.cli import main


def _record(frequency_hz: float, periods: float, per_period: int = 200) -> np.ndarray:
    """Sample times, s, covering ``periods`` periods at ``per_period`` samples each."""
    return np.linspace(0.0, periods / frequency_hz, int(periods * per_period) + 1)


@given(gain=st.floats(0.05, 20.0), phase=st.floats(-179.0, 179.0),
       frequency=st.floats(0.1, 10.0), rho=st.floats(0.5, 20.0),
       periods=st.floats(2.0, 8.0), start=st.floats(0.0, 2.0 * math.pi),
       offsets=st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0)))
def test_fit_recovers_gain_and_phase(gain, phase, frequency, rho, periods, start, offsets):
    """Any offset, any starting phase, a record that does not end on a whole period, and a
    transient confined to the first period (which the fit leaves out)."""
    t = _record(frequency, periods)
    w = 2.0 * math.pi * frequency
    amp_h = 7.0
    Fh = offsets[0] + amp_h * np.sin(w * t + start)
    Fa = offsets[1] + gain * rho * amp_h * np.sin(w * t + start + math.radians(phase))
    Fa = Fa + np.where(t < 0.95 / frequency, 500.0 * np.sin(7.3 * w * t), 0.0)
    got = amplification.measure(t, Fa, Fh, rho, frequency, "test")
    assert got.gain == pytest.approx(gain, rel=1e-6)
    assert got.phase_deg == pytest.approx(phase, abs=1e-5)
    assert (got.frequency, got.frequency_source) == (frequency, "test")


def test_phase_wraps_into_half_open_interval():
    """A sign flip is +180 degrees, never -180."""
    t = _record(1.0, 4.0)
    Fh = np.sin(2.0 * math.pi * t)
    got = amplification.measure(t, -3.0 * Fh, Fh, 3.0, 1.0, "test")
    assert got.gain == pytest.approx(1.0) and got.phase_deg == pytest.approx(180.0)
    assert -180.0 < got.phase_deg <= 180.0


def test_undefined_gain_is_none():
    """rho 0, a constant Fh, and a record shorter than two periods give no gain."""
    t = _record(1.0, 4.0)
    Fh = 5.0 + np.sin(2.0 * math.pi * t)
    assert amplification.measure(t, Fh, Fh, 0.0, 1.0, "x").gain is None
    flat = amplification.measure(t, Fh, np.full_like(t, 40.0), 4.0, 1.0, "x")
    assert flat.gain is None and flat.phase_deg is None
    short = _record(1.0, 1.9)
    assert amplification.measure(short, short, short, 4.0, 1.0, "x").gain is None


@given(frequency=st.floats(0.3, 20.0), harmonic=st.floats(0.0, 0.5),
       offset=st.floats(-50.0, 50.0), start=st.floats(0.0, 2.0 * math.pi))
def test_fft_finds_the_dominant_frequency(frequency, harmonic, offset, start):
    """A 10 s record at 1 kHz: the peak of the windowed spectrum, refined, within 1 % of the
    true frequency (the bin is 0.1 Hz, 0.5 % to 33 % of it), whatever the offset and a
    weaker second harmonic; ``measure`` without a frequency says it used the FFT."""
    t = np.arange(0.0, 10.0, 1e-3)
    w = 2.0 * math.pi * frequency
    Fh = offset + np.sin(w * t + start) + harmonic * np.sin(2.0 * w * t)
    f = amplification.dominant_frequency(t, Fh)
    assert f == pytest.approx(frequency, rel=0.01)
    got = amplification.measure(t, 2.0 * Fh, Fh, 2.0)
    assert got.frequency == f and got.frequency_source == amplification.FFT_SOURCE
    assert got.gain == pytest.approx(1.0, rel=1e-9) and got.phase_deg == pytest.approx(0.0, abs=1e-6)


def test_fft_of_a_constant_has_no_frequency():
    t = np.arange(0.0, 2.0, 1e-3)
    assert amplification.dominant_frequency(t, np.full_like(t, 3.0)) is None
    assert amplification.measure(t, t, np.full_like(t, 3.0), 4.0).gain is None


def _law_gain(s, cfg) -> complex:
    """``Fa*/(rho Fh)`` at the human's frequency when ``force_scaling`` tracks its law exactly.

    The law (docs/physics.md §6) is ``Fa* = (Mp/ML)((rho+1) Fh + Fe) - Fh - Fe``; with it,
    ``Mp a = Fa* + Fh + Fe + Ff`` gives ``ML a = (rho+1) Fh + Fe + (ML/Mp) Ff``. With the
    load ``Fe = -M g - M a`` and viscous friction ``Ff = -c v``, each force is a multiple of
    the motion's phasor ``X`` (``a = -w^2 X``, ``v = i w X``), whatever the human, so the
    ratio of the oscillating parts is a number.
    """
    w = 2.0 * math.pi * s.human.motion.frequency
    Mp, Mv, rho = s.load.mass, cfg.virtual_mass, cfg.rho
    M = sum(e.mass for e in s.environment if e.model == "mass")
    c = s.actuator.friction.viscous
    ML = Mp + Mv
    Fe = M * w * w  # -M a per unit X
    Fh = (-(ML + M) * w * w + ML / Mp * c * 1j * w) / (rho + 1.0)
    Fa = Mp / ML * ((rho + 1.0) * Fh + Fe) - Fh - Fe
    return Fa / (rho * Fh)


@pytest.fixture(scope="module")
def sinusoid(tmp_path_factory):
    """paper-sinusoid shortened to 4 s (two periods of its 0.5 Hz sine), compared through the
    CLI over force_scaling, passive_force_scaling and closed."""
    out = tmp_path_factory.mktemp("gain") / "cmp"
    code = main(["compare", "paper-sinusoid", "--set", "simulation.duration=4",
                 "--controllers", "force_scaling,passive_force_scaling,closed",
                 "--out", str(out), "--jobs", "2"])
    assert code == 0
    rows = json.loads((out / "comparison.json").read_text())["controllers"]
    return {r["controller"]: r for r in rows}, (out / "comparison.md").read_text(), out


def test_force_scaling_gain_is_the_laws(sinusoid):
    """The law is not ``Fa = rho Fh`` dynamically: its virtual-mass and load terms give
    0.895 at +3.6 degrees here (:func:`_law_gain`); force_scaling tracks its target to
    0.02 N RMS, so it must land within 0.02 and 2 degrees of that (measured 0.890, +3.4)."""
    rows, _, out = sinusoid
    s = sc.load(out / "force_scaling" / "scenario.yaml")  # the scenario as it ran
    law = _law_gain(s, s.controller)
    r = rows["force_scaling"]
    assert r["amplification_frequency"] == 0.5
    assert r["amplification_frequency_source"] == "human.motion sine"
    assert r["amplification_gain"] == pytest.approx(abs(law), abs=0.02)
    assert r["amplification_phase_deg"] == pytest.approx(math.degrees(cmath.phase(law)), abs=2.0)
    assert 0.8 < r["amplification_gain"] < 1.0
    assert r["derated_fraction"] is None


def test_rho_zero_is_null_and_the_table_shows_the_columns(sinusoid):
    rows, md, out = sinusoid
    closed = rows["closed"]
    assert closed["amplification_gain"] is None and closed["amplification_phase_deg"] is None
    assert closed["derated_fraction"] is None
    header = next(line for line in md.splitlines() if line.startswith("| controller |"))
    assert header.rstrip().endswith("| gain | phase deg | slope | start-up peak N |")
    assert "- **gain**:" in md and "- **phase deg**:" in md
    assert "- **slope**:" in md and "- **start-up peak N**:" in md
    assert "measured at 0.5 Hz, the frequency of the scenario's `human.motion sine`" in md
    line = next(x for x in md.splitlines() if x.startswith("| closed |"))
    assert line.rstrip().split(" | ")[-4:-2] == ["–", "–"]  # gain and phase
    assert closed["slope"] is None and closed["startup_peak_Fh"] > 0.0


def test_derated_fraction_in_row_and_report(sinusoid):
    rows, md, out = sinusoid
    frac = rows["passive_force_scaling"]["derated_fraction"]
    assert 0.0 <= frac <= 1.0
    report = (out / "passive_force_scaling" / "report.md").read_text()
    assert sum("| derated fraction |" in line for line in report.splitlines()) == 1
    assert f"{frac:.1%}" in report and f"`passive_force_scaling` {frac:.1%}" in md
    assert "derated fraction" not in (out / "force_scaling" / "report.md").read_text()


def test_without_a_sine_the_fft_frequency_gives_the_same_gain(sinusoid, tmp_path):
    """paper-sinusoid with its 0.5 Hz sine written as a chirp from 0.5 to 0.5 Hz (the same
    motion, not a ``sine``): the gain is measured at ``Fh``'s dominant frequency, which the
    output names, and matches the sine's within 2 % and 2 degrees."""
    rows, _, _ = sinusoid
    text = (Path(amplifier.__file__).parent / "scenarios" / "paper-sinusoid.yaml").read_text()
    sine = "motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}"
    assert sine in text
    path = tmp_path / "chirp.yaml"
    path.write_text(text.replace(sine, "motion: {type: chirp, amplitude: 0.05, f0: 0.5, "
                                       "f1: 0.5, duration: 1.0, offset: 0.1}"))
    out = tmp_path / "cmp"
    assert main(["compare", str(path), "--set", "simulation.duration=4", "--controllers",
                 "force_scaling", "--out", str(out), "--jobs", "1"]) == 0
    (row,) = json.loads((out / "comparison.json").read_text())["controllers"]
    assert row["amplification_frequency_source"] == amplification.FFT_SOURCE
    assert row["amplification_frequency"] == pytest.approx(0.5, rel=0.02)
    sine_row = rows["force_scaling"]
    assert row["amplification_gain"] == pytest.approx(sine_row["amplification_gain"], rel=0.02)
    assert row["amplification_phase_deg"] == pytest.approx(sine_row["amplification_phase_deg"],
                                                           abs=2.0)
    md = (out / "comparison.md").read_text()
    assert f"{amplification.FFT_SOURCE} of each run" in md


def test_passive_force_scaling_keeps_the_dynamic_gain(sinusoid):
    """Issue 10 item 3: ``passive_force_scaling``'s gain of ``Fa`` against ``rho Fh`` at the
    task's frequency at least 0.7x ``force_scaling``'s (the paper task, 0.5 Hz, through
    ``hpa compare``). With the old layer-1 defaults (``force_gain`` 100 /s,
    ``velocity_coupling`` 1e4 N/m: a 150 N s/m damper) it was 0.35x (docs/controllers.md)."""
    rows, _, _ = sinusoid
    fs, pfs = rows["force_scaling"], rows["passive_force_scaling"]
    assert pfs["amplification_gain"] >= 0.7 * fs["amplification_gain"]
    assert abs(pfs["amplification_phase_deg"]) < 60.0


def test_old_layer1_gains_lose_the_dynamic_gain(tmp_path):
    """The same measurement can fail: the 150 N s/m damper of the old defaults."""
    out = tmp_path / "cmp"
    code = main(["compare", "paper-sinusoid", "--set", "simulation.duration=4",
                 "--set", "controllers.1={type: passive_force_scaling, rho: 4.0, "
                 "virtual_mass: 1.0, force_gain: 100.0, velocity_coupling: 1.0e4}",
                 "--out", str(out), "--jobs", "1"])
    assert code == 0
    rows = {r["controller"]: r for r in
            json.loads((out / "comparison.json").read_text())["controllers"]}
    assert (rows["passive_force_scaling"]["amplification_gain"]
            < 0.5 * rows["force_scaling"]["amplification_gain"])


# ---------------------------------------------------------------- where the user feels it


@given(rho=st.floats(0.5, 20.0), frequency=st.floats(0.2, 3.0), amplitude=st.floats(0.5, 50.0),
       bias=st.floats(-50.0, 50.0), lag=st.floats(0.0, 0.002), noise=st.floats(0.0, 5.0),
       seed=st.integers(0, 2**31 - 1))
def test_felt_slope_is_rho_for_the_law_through_noise(rho, frequency, amplitude, bias, lag, noise,
                                                     seed):
    """``Fa = rho Fh`` (a small lag allowed) gives a slope of 1 whatever the bias, however
    much white noise above the band rides on ``Fa``: the 5 Hz low-pass takes it out. The
    tolerance is the lag's first-order cos term plus the residual of the noise inside the
    band (``noise sqrt(band/(fs/2))`` against the signal's amplitude, 4 sigma)."""
    t = np.arange(0.0, 4.0, 1e-3)
    Fh = bias + amplitude * np.sin(2 * np.pi * frequency * t)
    rng = np.random.default_rng(seed)
    Fa = rho * (bias + amplitude * np.sin(2 * np.pi * frequency * (t - lag)))
    Fa = Fa + rho * noise * rng.standard_normal(len(t))
    got = amplification.felt(t, Fh, Fa, rho)
    in_band = noise * math.sqrt(amplification.SLOPE_BAND / 500.0) / (amplitude / math.sqrt(2))
    tol = (1.0 - math.cos(2 * np.pi * frequency * lag)) + 4.0 * in_band + 1e-6
    assert got["slope"] == pytest.approx(1.0, abs=tol + 0.02)
    assert got["startup_peak_Fh"] == pytest.approx(np.max(np.abs(Fh[t < 0.5])))
    assert got["fh_std_settled"] == pytest.approx(np.std(Fh[t >= 1.0]))


def test_felt_is_none_where_it_is_undefined():
    """rho 0 or a constant human force has no slope; a record shorter than a second has no
    settled part."""
    t = np.arange(0.0, 3.0, 1e-3)
    assert amplification.felt(t, np.full(len(t), 5.0), 3.0 * t, 4.0)["slope"] is None
    assert amplification.felt(t, np.sin(t), np.sin(t), 0.0)["slope"] is None
    short = amplification.felt(t[:500], np.sin(t[:500]), np.sin(t[:500]), 4.0)
    assert short["slope"] is None and short["fh_std_settled"] is None
    assert short["startup_peak_Fh"] == pytest.approx(np.max(np.abs(np.sin(t[:500]))))


@given(signal=st.lists(st.floats(-1e3, 1e3), min_size=8, max_size=200),
       band=st.floats(1.0, 100.0))
def test_low_pass_keeps_ends_and_never_adds_energy_above_its_input(signal, band):
    """The zero-phase cut keeps the linear trend through the ends and removes energy: the
    filtered residual about the trend is no larger (in L2) than the input's."""
    y = np.asarray(signal)
    t = np.arange(len(y)) * 1e-3
    out = amplification.low_pass(t, y, band)
    trend = y[0] + (y[-1] - y[0]) * (t - t[0]) / (t[-1] - t[0])
    assert np.linalg.norm(out - trend) <= np.linalg.norm(y - trend) * (1 + 1e-9) + 1e-9

"""A seeded passivity campaign over operating boxes, for every controller (issue 10).

    python benchmarks/campaign.py [--n 20] [--seed 0] [--jobs 1] [--duration 3]
                                  [--boxes contact_lag,contact_stiff,lifting,release]
                                  [--controllers passive_force_scaling,force_scaling,...]
                                  [--out runs/campaign] [--pfs-set KEY=VALUE ...]
                                  [--actuator double_acting] [--set PATH=VALUE ...]
                                  [--range NAME=LO:HI ...] [--sensors]

Each *box* is a base scenario (``benchmarks/boxes/<box>.yaml``) and ranges for its
parameters; a *variant* is one draw of every parameter (log-uniform where the range spans
decades, uniform otherwise), made reproducible by ``--seed`` (variant ``i`` of box ``b``
depends on ``(seed, b, i)`` only, so a bigger ``--n`` keeps the first variants). Each
variant is built through the project's own scenario machinery
(:func:`amplifier.scenario.loads` with ``--set``-style overrides, then
:func:`amplifier.scenario.with_controller`) and run with :func:`amplifier.runner.run`,
once per controller, every controller at the same ``rho`` and the same ``c2``: the run
starts from the same state and every tank starts empty (the controllers' defaults).

The boxes (docs/controllers.md has the measured table):

- ``contact_lag``: an impedance human (arm 500-5000 N/m) carries a load (1-30 kg, under
  gravity) into a wall (1e4-1e7 N/m) on every upstroke of a 0.1-1.5 Hz motion, through a
  spool with a first-order lag of 1-10 ms;
- ``contact_stiff``: the same without spool lag, the arm stiff (2000-5000 N/m);
- ``lifting``: the human lifts and lowers a load (1-30 kg) without contact, spool lag
  0-10 ms;
- ``release``: a prescribed push (5-40 N) on a cart (1-30 kg) on a return spring
  (500-5000 N/m), let go mid-stroke; spool lag 0-10 ms; the chamber starts at
  atmospheric pressure (``c2 = 0``);
- ``push_pull``: an impedance human (arm 500-5000 N/m) moves a cart (1-30 kg, no gravity)
  back and forth at 0.1-1.5 Hz through a double-acting amplifier (one 5/3 valve, spool
  lag 0-10 ms): the human's force changes sign. Always double-acting.

``--sensors`` draws the sensors too (:data:`SENSORS`: velocity noise 0-2 mm/s, noise 0-2 N
on both force sensors, pressure noise 0-500 Pa, a delay of 0-4 ms), from a stream of
their own, so variant ``i`` keeps the other parameters it has without them.

``--actuator double_acting`` runs every box on the double-acting actuator (docs/physics.md
§10): ``actuator.type=double_acting`` is the first override of each base, with the rod
side's documented defaults (rod diameter, rod-side dead length, ``p_rod = Patm``, so the
same cap-side pressure gives the same force ``(p - Patm) A1`` and the same equilibrium).

Every box draws ``rho`` in 1-20 and the control rate in 100-2000 Hz (log). The runs start
at the static equilibrium of the variant (``Fa = rho Fh``), so no start-up jolt decides
the verdict: :func:`overrides` sets it explicitly, the same floats the base scenarios'
``actuator.initial.p: equilibrium`` and ``human.motion.offset: equilibrium`` resolve to
(:mod:`amplifier.equilibrium`; ``tests/test_equilibrium.py``), which ``hpa worst`` over a
box uses.

``--range NAME=LO:HI`` (repeatable) draws a parameter over another range, its scale kept
(the same numbers in ``[0, 1)``, so variant ``i`` moves within the new range): the low
control rates' stress of benchmarks/results/campaign-history.md ("Sixth pass") is ``--boxes contact_lag,contact_stiff,lifting
--range control_rate=100:160 --range load=1:6 --range rho=5:20``.

``--pfs-set KEY=VALUE`` (repeatable) sets a key of ``passive_force_scaling``'s config in
every run (bad keys or values: exit 2, nothing run), to measure an option over the boxes.

Outputs in ``--out`` (each written whole, or not at all): ``campaign.md`` (the table),
``campaign.csv`` (the same numbers), ``variants.csv`` (one row per run: the parameters,
the verdict and the ``--set`` overrides of ``benchmarks/boxes/<box>.yaml``; the controller
runs at the row's ``rho``, so :func:`build` with the row's parameters replays it).
Columns of the table, per box and controller:

- ``violating``: fraction of the variants whose verdict is not passive (exergy storage);
- ``worst margin J``: the smallest ``min_margin`` over the variants (negative: violated);
- ``median pos RMS mm``: median over the variants of the RMS of ``x - x_ref``;
- ``failed``: runs whose simulation failed (judged on the part simulated);
- lifting only: ``Fa mean / fs``, the median over the variants of mean(Fa) divided by
  force_scaling's on the same variant (issue 10 item 3: within 5 %), and ``std Fh / fs``,
  std(Fh) divided by force_scaling's (at most 1.5), each with its worst value;
- ``derated``: median of the controller's ``derated_fraction`` diagnostic, where it has one;
- where the user feels the amplification (:func:`amplifier.amplification.felt`), medians
  over the variants where ``force_scaling`` is passive (their number: ``fs passive``): ``std
  Fh after 1 s / fs`` (the human force's spread after the start-up, against
  force_scaling's on the same variant), ``slope / rho`` (of ``Fa`` on ``Fh``, low-passed
  below 5 Hz: 1 is ``Fa = rho Fh``) and ``start-up peak / fs`` (the largest ``|Fh|`` over
  the first 0.5 s, against force_scaling's).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BOXES_DIR = HERE / "boxes"
G = 9.81
"""Gravitational acceleration m/s^2 of the boxes' loads (as in the base scenarios)."""

CONTROLLERS = ("passive_force_scaling", "force_scaling", "pi_force", "passivity_observer",
               "energy_tank")
"""Every amplifying controller; the wrappers run on ``force_scaling``."""


@dataclass(frozen=True)
class Range:
    """A parameter's range: ``lo..hi`` in its unit, drawn log-uniform if ``log``."""

    lo: float
    hi: float
    log: bool = False

    def draw(self, u: float) -> float:
        """The value at ``u`` in ``[0, 1)``."""
        if self.lo == self.hi:
            return self.lo
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


COMMON = {"rho": Range(1.0, 20.0), "control_rate": Range(100.0, 2000.0, log=True)}
"""Ranges every box draws: rho (1), control rate Hz."""

BOXES: dict[str, dict[str, Range]] = {
    "contact_lag": {**COMMON, "lag": Range(1e-3, 10e-3), "wall": Range(1e4, 1e7, log=True),
                    "load": Range(1.0, 30.0), "arm": Range(500.0, 5000.0),
                    "frequency": Range(0.1, 1.5)},
    "contact_stiff": {**COMMON, "lag": Range(0.0, 0.0), "wall": Range(1e4, 1e7, log=True),
                      "load": Range(1.0, 30.0), "arm": Range(2000.0, 5000.0),
                      "frequency": Range(0.1, 1.5)},
    "lifting": {**COMMON, "lag": Range(0.0, 10e-3), "load": Range(1.0, 30.0),
                "arm": Range(500.0, 5000.0), "frequency": Range(0.1, 1.5)},
    "release": {**COMMON, "lag": Range(0.0, 10e-3), "load": Range(1.0, 30.0),
                "spring": Range(500.0, 5000.0), "push": Range(5.0, 40.0)},
    "push_pull": {**COMMON, "lag": Range(0.0, 10e-3), "load": Range(1.0, 30.0),
                  "arm": Range(500.0, 5000.0), "frequency": Range(0.1, 1.5)},
}
"""Parameter ranges per box (SI: rho 1, control_rate Hz, lag s, wall/arm/spring N/m, load
kg, frequency Hz, push N)."""

SENSORS: dict[str, Range] = {"noise_v": Range(0.0, 2e-3), "noise_F": Range(0.0, 2.0),
                             "noise_p": Range(0.0, 500.0), "delay": Range(0.0, 4e-3)}
"""The sensor axes of ``--sensors`` (SI: velocity noise std m/s, force noise std N on both
force sensors, pressure noise std Pa, delay s), drawn uniform from a stream of their own so
the other parameters of variant ``i`` stay those drawn without them."""

DOUBLE_ONLY = ("push_pull",)
"""Boxes whose base is double-acting: a single chamber cannot amplify a force that changes
sign (docs/physics.md §9)."""

X_REST = 0.08
"""Equilibrium piston position m of the contact and lifting boxes (the wall is 3 cm above)."""


def draw(box: str, seed: int, i: int,
         ranges: dict[str, tuple[float, float]] | None = None,
         sensors: bool = False) -> dict[str, float]:
    """Variant ``i`` of ``box``: one value per parameter of :data:`BOXES` (reproducible).
    ``ranges`` (``--range``) replaces a parameter's ``(lo, hi)``, its scale (log or
    uniform) kept; the draws are the same numbers in ``[0, 1)``. ``sensors`` adds the
    :data:`SENSORS` axes."""
    b = list(BOXES).index(box)
    rng = np.random.default_rng([seed, b, i])
    out = {}
    for k, r in BOXES[box].items():
        if ranges and k in ranges and r.lo != r.hi:
            r = Range(ranges[k][0], ranges[k][1], log=r.log)
        out[k] = r.draw(float(rng.random()))
    if sensors:
        rng = np.random.default_rng([seed, b, i, 1])
        for k, r in SENSORS.items():
            out[k] = r.draw(float(rng.random()))
    return out


def parse_ranges(items: list[str], boxes: list[str]) -> tuple[dict, list[str]]:
    """``--range NAME=LO:HI`` items as ``{NAME: (lo, hi)}`` and one problem line per bad
    item (a parameter no chosen box draws, not two numbers, ``LO > HI``, or a log-drawn
    parameter not above 0)."""
    out, problems = {}, []
    for item in items:
        name, sep, span = item.partition("=")
        name = name.strip()
        lo_s, sep2, hi_s = span.partition(":")
        drawn = {k: r for b in boxes for k, r in BOXES[b].items() if r.lo != r.hi}
        if not sep or not sep2 or name not in drawn:
            problems.append(f"campaign.py: --range {item!r}: expected NAME=LO:HI with NAME one "
                            f"of {', '.join(sorted(drawn))}")
            continue
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            problems.append(f"campaign.py: --range {item!r}: LO and HI must be numbers")
            continue
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or (drawn[name].log
                                                                      and lo <= 0.0):
            problems.append(f"campaign.py: --range {item!r}: expected finite LO <= HI"
                            + (", both > 0 (drawn log-uniform)" if drawn[name].log else ""))
            continue
        out[name] = (lo, hi)
    return out, problems


def _fmt(v: float) -> str:
    return repr(float(v))


def overrides(box: str, p: dict[str, float], base) -> list[str]:
    """``--set`` overrides of the base scenario for variant ``p``: the parameters and the
    static equilibrium they start at (``Fa = rho Fh``, docs/physics.md §6)."""
    a = base.actuator
    A1, Ap, patm = a.A1, a.Ap, base.ambient.p
    out = [f"simulation.control_rate={_fmt(p['control_rate'])}",
           f"valve.time_constant={_fmt(p['lag'])}"]
    if "noise_v" in p:
        out += [f"sensors.noise.v={_fmt(p['noise_v'])}", f"sensors.noise.Fh={_fmt(p['noise_F'])}",
                f"sensors.noise.Fe={_fmt(p['noise_F'])}", f"sensors.noise.p={_fmt(p['noise_p'])}",
                f"sensors.delay={_fmt(p['delay'])}"]
    if box == "push_pull":
        out += [f"environment.0.mass={_fmt(p['load'])}",
                f"human.stiffness={_fmt(p['arm'])}",
                f"human.motion.frequency={_fmt(p['frequency'])}"]
        return out
    if box == "release":
        out += [f"environment.0.mass={_fmt(p['load'])}",
                f"environment.1.stiffness={_fmt(p['spring'])}",
                f"human.force.before={_fmt(p['push'])}"]
        return out
    weight = p["load"] * G                      # N, carried by (rho+1) Fh at rest
    fh = weight / (p["rho"] + 1.0)
    fa = p["rho"] * fh
    pressure = patm * Ap / A1 + fa / A1         # Fa = P A1 - Patm Ap
    out += [f"environment.0.mass={_fmt(p['load'])}",
            f"human.stiffness={_fmt(p['arm'])}",
            f"human.motion.frequency={_fmt(p['frequency'])}",
            f"human.motion.offset={_fmt(X_REST + fh / p['arm'])}",
            f"actuator.initial.x={_fmt(X_REST)}",
            f"actuator.initial.p={_fmt(pressure)}"]
    if box.startswith("contact"):
        out.append(f"environment.1.stiffness={_fmt(p['wall'])}")
    return out


def controller_config(name: str, rho: float) -> dict:
    """The config of controller ``name`` at ``rho`` (wrappers around force_scaling), every
    other key at its default (tanks empty: the same ``c2`` for all)."""
    flat = {"type": "force_scaling", "rho": rho}
    if name in ("passivity_observer", "energy_tank"):
        return {"type": name, "inner": flat}
    return {"type": name, "rho": rho}


def base_text(box: str) -> str:
    """The base scenario YAML of ``box``."""
    return (BOXES_DIR / f"{box}.yaml").read_text(encoding="utf-8")


ACTUATORS = ("single_acting", "double_acting")
"""The ``--actuator`` choices: the boxes' own single chamber, or ``actuator.type=double_acting``."""


def build(box: str, p: dict[str, float], controller: str, duration: float | None = None,
          settings: dict | None = None, actuator: str = "single_acting",
          extra: list[str] | None = None):
    """The validated scenario of one run (raises ``ScenarioError`` if invalid) and its
    overrides; ``settings`` are extra keys of the controller's config; ``actuator``
    ``double_acting`` adds ``actuator.type=double_acting`` first; ``extra`` are further
    ``--set`` overrides, applied last (e.g. ``valve.configuration=dual_three_way``)."""
    from amplifier import scenario

    text = base_text(box)
    source = str(BOXES_DIR / f"{box}.yaml")
    base = scenario.loads(text, source=source, base_dir=BOXES_DIR)
    sets = overrides(box, p, base)
    if actuator == "double_acting" and box not in DOUBLE_ONLY:
        sets.insert(0, "actuator.type=double_acting")
    if duration is not None:
        sets.append(f"simulation.duration={_fmt(duration)}")
    sets += list(extra or ())
    s = scenario.loads(text, source=source, base_dir=BOXES_DIR, overrides=sets)
    config = {**controller_config(controller, p["rho"]), **(settings or {})}
    return scenario.with_controller(s, config), sets


def run_one(task: tuple) -> dict:
    """Simulate and judge one ``(box, i, params, controller, duration)``; its row."""
    from amplifier import runner
    from amplifier.amplification import felt

    box, i, p, name, duration, *rest = task
    settings = rest[0] if rest and name == "passive_force_scaling" else None
    actuator = rest[1] if len(rest) > 1 else "single_acting"
    extra = rest[2] if len(rest) > 2 else []
    row = {"box": box, "variant": i, "controller": name, **p}
    t0 = time.perf_counter()
    try:
        s, sets = build(box, p, name, duration, settings or None, actuator=actuator,
                        extra=extra)
        res = runner.run(s, None, plots=False)
    except Exception as exc:  # one broken run must not stop the campaign; it is counted
        row.update(status="error", reason=f"{type(exc).__name__}: {exc}")
        return row
    tr, v = res.trajectory, res.verdict
    fa, fh = np.asarray(tr["Fa"]), np.asarray(tr["Fh"])
    row.update(status=tr.status, passive=bool(v.passive), min_margin=float(v.main.min_margin),
               c2=float(v.main.c2), pos_rms=v.tracking.get("position_rms_error"),
               fa_mean=float(np.mean(fa)), fh_std=float(np.std(fh)),
               **felt(np.asarray(tr["t"]), fh, fa, p["rho"]),
               derated=tr.diagnostics.get("derated_fraction"),
               wall_time=time.perf_counter() - t0, overrides=" ".join(sets))
    return row


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else None


def summarise(rows: list[dict], controllers, boxes) -> list[dict]:
    """One summary row per (box, controller) with the table's columns."""
    ref = {(r["box"], r["variant"]): r for r in rows
           if r["controller"] == "force_scaling" and r.get("status") == "ok"}
    out = []
    for box in boxes:
        for name in controllers:
            rs = [r for r in rows if r["box"] == box and r["controller"] == name]
            ok = [r for r in rs if r.get("status") in ("ok", "failed")]
            bad = [r for r in ok if not r["passive"]]
            worst = min(ok, key=lambda r: r["min_margin"]) if ok else None
            summ = {"box": box, "controller": name, "n": len(rs),
                    "violating": len(bad) / len(ok) if ok else None,
                    "worst_margin_J": worst["min_margin"] if worst else None,
                    "worst_variant": worst["variant"] if worst else None,
                    "median_violation_J": _median([r["min_margin"] for r in bad]),
                    "median_pos_rms_mm": (lambda m: None if m is None else 1e3 * m)(
                        _median([r["pos_rms"] for r in ok])),
                    "failed": sum(r.get("status") != "ok" for r in rs),
                    "derated": _median([r.get("derated") for r in ok]),
                    "fa_ratio": None, "fa_ratio_worst": None,
                    "fh_std_ratio": None, "fh_std_ratio_worst": None}
            # where the user feels it, on the variants where force_scaling is passive
            pas = [(r, ref[(box, r["variant"])]) for r in ok if (box, r["variant"]) in ref
                   and ref[(box, r["variant"])].get("passive")]
            for key, col in (("settled_std_ratio", "fh_std_settled"),
                             ("startup_ratio", "startup_peak_Fh")):
                xs = [a[col] / b[col] for a, b in pas if a.get(col) and b.get(col)]
                summ[key] = statistics.median(xs) if xs else None
            sl = [a["slope"] for a, b in pas if a.get("slope") is not None]
            summ["slope"] = statistics.median(sl) if sl else None
            summ["n_fs_passive"] = len(pas)
            if box == "lifting":
                fa = [r["fa_mean"] / ref[(box, r["variant"])]["fa_mean"] for r in ok
                      if (box, r["variant"]) in ref]
                fh = [r["fh_std"] / ref[(box, r["variant"])]["fh_std"] for r in ok
                      if (box, r["variant"]) in ref and ref[(box, r["variant"])]["fh_std"] > 0]
                if fa:
                    summ["fa_ratio"] = statistics.median(fa)
                    summ["fa_ratio_worst"] = min(fa, key=lambda x: -abs(x - 1.0))
                if fh:
                    summ["fh_std_ratio"] = statistics.median(fh)
                    summ["fh_std_ratio_worst"] = max(fh)
            out.append(summ)
    return out


def _num(x, fmt: str) -> str:
    return "" if x is None else format(x, fmt)


def markdown(summary: list[dict], args, elapsed: float) -> str:
    """The campaign table as Markdown."""
    actuator = getattr(args, "actuator", "single_acting")
    extra = f" --actuator {actuator}" if actuator != "single_acting" else ""
    extra += "".join(f" --set {x}" for x in getattr(args, "sets", []))
    on = f" on the {actuator.replace('_', '-')} actuator" if extra else ""
    extra += "".join(f" --range {x}" for x in getattr(args, "ranges", []))
    extra += " --sensors" if getattr(args, "sensors", False) else ""
    lines = [f"Campaign{on}: {args.n} variants per box, seed {args.seed}, "
             f"{args.duration:g} s per run, {elapsed / 60:.1f} min "
             f"(`python benchmarks/campaign.py --n {args.n} --seed {args.seed} "
             f"--duration {args.duration:g}{extra}`).", "",
             "| box | controller | violating | worst margin J | median violation J | "
             "median pos RMS mm | failed | Fa mean / fs (worst) | std Fh / fs (worst) | derated | "
             "std Fh after 1 s / fs | slope / rho | start-up peak / fs | fs passive |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in summary:
        fa = (f"{r['fa_ratio']:.3f} ({r['fa_ratio_worst']:.3f})"
              if r["fa_ratio"] is not None else "")
        fh = (f"{r['fh_std_ratio']:.2f} ({r['fh_std_ratio_worst']:.2f})"
              if r["fh_std_ratio"] is not None else "")
        viol = "" if r["violating"] is None else f"{100 * r['violating']:.1f} %"
        lines.append(f"| {r['box']} | {r['controller']} | {viol} | "
                     f"{_num(r['worst_margin_J'], '.3g')} | {_num(r['median_violation_J'], '.3g')} | "
                     f"{_num(r['median_pos_rms_mm'], '.2f')} | {r['failed']} | {fa} | {fh} | "
                     f"{_num(r['derated'], '.2f')} | {_num(r['settled_std_ratio'], '.2f')} | "
                     f"{_num(r['slope'], '.3f')} | {_num(r['startup_ratio'], '.2f')} | "
                     f"{r['n_fs_passive']} |")
    return "\n".join(lines) + "\n"


def _csv_text(rows: list[dict]) -> str:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def _write_whole(folder: Path, files: dict[str, str]) -> None:
    """Write every file through a temporary name, then rename: whole or not at all."""
    folder.mkdir(parents=True, exist_ok=True)
    tmp = {}
    try:
        for name, text in files.items():
            t = folder / f".{name}.tmp"
            t.write_text(text, encoding="utf-8")
            tmp[name] = t
        for name, t in tmp.items():
            os.replace(t, folder / name)
    finally:
        for t in tmp.values():
            if t.exists():
                t.unlink()


def _list(text: str, known, what: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    unknown = [x for x in items if x not in known]
    if unknown or not items:
        raise SystemExit(f"campaign.py: --{what}: unknown {', '.join(map(repr, unknown)) or 'none given'}"
                         f" (expected a comma-separated list of {', '.join(known)})")
    return items


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="variants per box (200 for the real table)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated time per run, s")
    ap.add_argument("--boxes", default=",".join(BOXES))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--out", type=Path, default=Path("runs/campaign"))
    ap.add_argument("--pfs-set", action="append", default=[], metavar="KEY=VALUE",
                    help="a key of passive_force_scaling's config for every run (repeatable; "
                         "VALUE read as YAML), e.g. --pfs-set lag_damping=2")
    ap.add_argument("--actuator", choices=ACTUATORS, default="single_acting",
                    help="run every box on this actuator (docs/physics.md §10)")
    ap.add_argument("--range", dest="ranges", action="append", default=[],
                    metavar="NAME=LO:HI",
                    help="draw parameter NAME over LO-HI instead of its box's range, scale "
                         "kept (repeatable; e.g. the low control rates' stress: "
                         "--range control_rate=100:160 --range load=1:6 --range rho=5:20)")
    ap.add_argument("--sensors", action="store_true",
                    help="draw the sensors too: velocity noise 0-2 mm/s, force noise 0-2 N, "
                         "pressure noise 0-500 Pa, delay 0-4 ms (SENSORS)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                    help="a further override of every box's base, applied last (repeatable; "
                         "e.g. valve.configuration=dual_three_way)")
    args = ap.parse_args(argv)
    if args.n < 1 or args.jobs < 1 or not args.duration > 0:
        print("campaign.py: --n and --jobs must be >= 1, --duration > 0", file=sys.stderr)
        return 2
    try:
        boxes = _list(args.boxes, list(BOXES), "boxes")
        controllers = _list(args.controllers, list(CONTROLLERS), "controllers")
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    ranges, problems = parse_ranges(args.ranges, boxes)
    if problems:
        for line in problems:
            print(line, file=sys.stderr)
        return 2
    settings = {}
    for item in args.pfs_set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            print(f"campaign.py: --pfs-set {item!r}: expected KEY=VALUE", file=sys.stderr)
            return 2
        import yaml
        settings[key.strip()] = yaml.safe_load(value)
    if settings:
        try:
            build(boxes[0], draw(boxes[0], args.seed, 0, ranges, args.sensors),
                  "passive_force_scaling", None, settings)
        except Exception as exc:  # the scenario machinery names the bad key and value
            print(f"campaign.py: --pfs-set: {exc}", file=sys.stderr)
            return 2
    needed = controllers if "force_scaling" in controllers else controllers + ["force_scaling"]
    if args.actuator != "single_acting" or args.sets:
        # the overrides every run shares: refused up front, one line per problem (exit 2)
        from amplifier.scenario import ScenarioError

        try:
            for box in boxes:
                build(box, draw(box, args.seed, 0, ranges, args.sensors), needed[0], args.duration,
                      actuator=args.actuator, extra=args.sets)
        except ScenarioError as exc:
            for line in exc.problems:
                print(f"campaign.py: --set: {line}", file=sys.stderr)
            return 2
    tasks = [(box, i, draw(box, args.seed, i, ranges, args.sensors), name, args.duration, settings,
              args.actuator, args.sets)
             for box in boxes for i in range(args.n) for name in needed]
    t0 = time.perf_counter()
    rows = []
    if args.jobs == 1:
        for k, t in enumerate(tasks):
            rows.append(run_one(t))
            print(f"\r{k + 1}/{len(tasks)}", end="", file=sys.stderr, flush=True)
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            for k, r in enumerate(pool.map(run_one, tasks, chunksize=4)):
                rows.append(r)
                print(f"\r{k + 1}/{len(tasks)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    elapsed = time.perf_counter() - t0
    summary = summarise(rows, controllers, boxes)
    md = markdown(summary, args, elapsed)
    _write_whole(args.out, {"campaign.md": md, "campaign.csv": _csv_text(summary),
                            "variants.csv": _csv_text(rows)})
    print(md)
    print(f"written: {args.out}/campaign.md, campaign.csv, variants.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())

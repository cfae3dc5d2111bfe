"""Mean actuator force on the lifting box against the load's share (issue 10 item 3).

The campaign's ``Fa mean / fs`` column (:mod:`benchmarks.campaign`) divides each
controller's mean(Fa) by ``force_scaling``'s on the same variant. Where ``force_scaling``
rings in a limit cycle (it violates passivity on about half of the lifting variants) its
own mean is not the load's share: the cycle rides above the human's set point and the
human pulls it down on average, so its mean(Fa) exceeds ``rho/(rho+1) m g``. This script
reads a campaign's ``variants.csv`` and splits the figure:

- ``Fa mean / share``: the median over the lifting variants of mean(Fa) divided by the
  load's share ``rho/(rho+1) m g`` N (``m`` the drawn load, ``g`` 9.81 m/s^2; the
  machine's own mass is not under gravity in the boxes), the force the static target asks
  for (docs/physics.md §6), with the 10th-90th percentiles;
- ``/ fs`` over the variants where ``force_scaling`` is passive and over those where it
  violates, and ``force_scaling``'s own ``Fa mean / share``.

Usage: ``python benchmarks/lift_share.py OUT/variants.csv [...]`` (one campaign output per
argument, e.g. ``--boxes lifting --controllers passive_force_scaling,force_scaling``);
prints a markdown table, one row per file and controller.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

G = 9.81
"""Gravitational acceleration m/s^2 of the boxes' loads (as in :mod:`benchmarks.campaign`)."""


def _spread(xs: list[float]) -> str:
    """``median [p10..p90]`` of ``xs``; empty if there are none."""
    if not xs:
        return ""
    s = sorted(xs)
    lo, hi = s[len(s) // 10], s[min(len(s) - 1, len(s) - 1 - len(s) // 10)]
    return f"{statistics.median(s):.3f} [{lo:.3f}..{hi:.3f}]"


def _median(xs: list[float]) -> str:
    return f"{statistics.median(xs):.3f}" if xs else ""


def rows_of(path: Path) -> list[dict]:
    """The table's rows of one ``variants.csv``: one per controller besides force_scaling."""
    runs: dict[int, dict[str, dict]] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if r["box"] == "lifting" and r.get("status") in ("ok", "failed"):
                runs.setdefault(int(r["variant"]), {})[r["controller"]] = r
    names = sorted({c for d in runs.values() for c in d} - {"force_scaling"})
    out = []
    for name in names:
        share, fs_share, on_passive, on_violating = [], [], [], []
        for d in runs.values():
            if name not in d:
                continue
            r = d[name]
            load_share = float(r["rho"]) / (float(r["rho"]) + 1.0) * float(r["load"]) * G
            share.append(float(r["fa_mean"]) / load_share)
            ref = d.get("force_scaling")
            if ref is None or float(ref["fa_mean"]) == 0.0:
                continue
            fs_share.append(float(ref["fa_mean"]) / load_share)
            ratio = float(r["fa_mean"]) / float(ref["fa_mean"])
            (on_passive if ref["passive"] == "True" else on_violating).append(ratio)
        out.append({"file": str(path), "controller": name, "n": len(share),
                    "share": _spread(share), "fs_share": _spread(fs_share),
                    "all": _median(on_passive + on_violating),
                    "passive": f"{_median(on_passive)} ({len(on_passive)})",
                    "violating": f"{_median(on_violating)} ({len(on_violating)})"})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("variants", nargs="+", type=Path, help="a campaign's variants.csv")
    args = ap.parse_args(argv)
    problems = [f"{p}: not a file" for p in args.variants if not p.is_file()]
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 2
    print("| campaign | controller | variants | Fa mean / share [p10..p90] | Fa mean / fs, all "
          "| / fs where fs passive (n) | / fs where fs violates (n) "
          "| fs: Fa mean / share [p10..p90] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for path in args.variants:
        try:
            rows = rows_of(path)
        except (KeyError, ValueError) as exc:
            print(f"{path}: not a campaign's variants.csv ({exc})", file=sys.stderr)
            return 2
        for r in rows:
            print(f"| {r['file']} | {r['controller']} | {r['n']} | {r['share']} | {r['all']} "
                  f"| {r['passive']} | {r['violating']} | {r['fs_share']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

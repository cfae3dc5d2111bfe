"""``sweep.json``: what makes a sweep this sweep, so that ``--resume`` continues only it.

A sweep folder gets ``sweep.json`` when it is claimed, before any row is written: the
fingerprint of the sweep (docs/reference.md, "The sweep folder"):

- ``scenario``: the SHA-256 of the resolved base scenario (every default filled in, the
  ``--set`` and ``--duration`` applied) and of the table files it reads;
- ``set`` and ``duration``: the ``--set`` values and ``--duration`` as given;
- ``vary``: the axes (path, scale, bounds, count or list);
- ``samples`` and ``seed`` (the seed only matters to ``--samples``);
- ``controllers``: the ``--controllers`` (empty: the scenario's own).

``--resume`` compares the fingerprint of the command with the folder's and refuses
(:class:`NotTheSameSweep`, exit code 2) another sweep, one line per difference, so rows of
two different sweeps never share a ``results.csv``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Sequence

from amplifier.scenario import ScenarioError
from amplifier.sweeps.axes import Axis, _fmt

FILE = "sweep.json"
"""The fingerprint's file name in the sweep folder."""

FORMAT = 1
"""Version of the fingerprint's layout."""


def _axis(a: Axis) -> dict:
    if a.scale == "list":
        return {"path": a.path, "scale": "list", "values": [float(v) for v in a.values]}
    return {"path": a.path, "scale": a.scale, "lo": float(a.lo), "hi": float(a.hi), "n": a.n}


def _axis_text(doc: dict) -> str:
    if doc.get("scale") == "list":
        return f"{doc.get('path')}=" + ",".join(_fmt(v) for v in doc.get("values", ()))
    n = doc.get("n")
    return (f"{doc.get('path')}={_fmt(doc.get('lo', 0.0))}:{_fmt(doc.get('hi', 0.0))}:"
            f"{doc.get('scale')}" + (f":{n}" if n else ""))


def scenario_digest(data: dict, tables: Sequence[Path] = ()) -> str:
    """SHA-256 of a resolved scenario (canonical JSON) and of the table files it reads."""
    h = hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":"),
                                  default=str).encode("utf-8"))
    for path in sorted(str(t) for t in tables):
        h.update(b"\0" + path.encode("utf-8", "surrogateescape") + b"\0")
        try:
            h.update(hashlib.sha256(Path(path).read_bytes()).digest())
        except OSError:
            h.update(b"unreadable")
    return h.hexdigest()


def of(ctx, axes: Sequence[Axis], *, overrides: Sequence[str] = (),
       duration: float | None = None, samples: int | None = None, seed: int = 0,
       controllers: Sequence[str] = ()) -> dict:
    """The fingerprint of a sweep of context ``ctx`` (:class:`amplifier.sweeps.variant.Context`)."""
    from amplifier import scenario

    try:
        base = scenario.from_dict(ctx.data, source=ctx.source, base_dir=ctx.base_dir)
        tables = list(scenario.table_files(base, "tables").values())
    except Exception:  # the base validated in prepare(); no tables to name otherwise
        tables = []
    return {"format": FORMAT, "scenario": scenario_digest(ctx.data, tables),
            "name": ctx.data.get("name"), "set": list(overrides),
            "duration": None if duration is None else float(duration),
            "vary": [_axis(a) for a in axes], "samples": samples,
            "seed": int(seed), "controllers": list(controllers)}


def to_text(doc: dict) -> str:
    """The fingerprint as the text of ``sweep.json``."""
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


class NotTheSameSweep(ScenarioError):
    """``--resume`` of a folder that holds another sweep (exit code 2, like bad input);
    ``problems`` are the lines, one per difference."""


def read(folder: Path, option: str = "--resume") -> dict:
    """The fingerprint stored in sweep folder ``folder``.

    Raises
    ------
    NotTheSameSweep
        There is none (a folder of an older hpa, or one whose ``sweep.json`` was removed),
        or it is not a fingerprint.
    amplifier.safe_files.NotRegularFile
        ``sweep.json`` is a link, a FIFO, a socket or a device.
    """
    from amplifier.safe_files import open_regular

    path = Path(folder) / FILE
    try:
        with open_regular(path, "rb", option=option) as f:
            doc = json.loads(f.read(1 << 20).decode("utf-8"))
    except FileNotFoundError:
        raise NotTheSameSweep([f"{folder}: {option}: the folder has no {FILE} (the "
                               f"fingerprint of its sweep), so it cannot be checked to be this "
                               f"sweep; pass --overwrite to start again"]) from None
    except (UnicodeDecodeError, ValueError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise NotTheSameSweep([f"{path}: {option}: not a sweep fingerprint hpa wrote; pass "
                               f"--overwrite to start again"])
    return doc


def differences(stored: dict, now: dict) -> list[str]:
    """What differs between the folder's fingerprint and this command's, in words."""
    out = []

    def show(v: Any) -> str:
        return "none" if v in (None, []) else (" ".join(str(x) for x in v)
                                                if isinstance(v, list) else str(v))

    if stored.get("set") != now["set"]:
        out.append(f"--set differs (the sweep had {show(stored.get('set'))}, this command "
                   f"{show(now['set'])})")
    if stored.get("duration") != now["duration"]:
        out.append(f"--duration differs (the sweep had {show(stored.get('duration'))}, this "
                   f"command {show(now['duration'])})")
    if stored.get("vary") != now["vary"]:
        was = [_axis_text(a) for a in stored.get("vary") or () if isinstance(a, dict)]
        out.append(f"--vary differs (the sweep had {show(was)}, this command "
                   f"{show([_axis_text(a) for a in now['vary']])})")
    if stored.get("samples") != now["samples"]:
        out.append(f"--samples differs (the sweep had {show(stored.get('samples'))}, this "
                   f"command {show(now['samples'])})")
    elif now["samples"] is not None and stored.get("seed") != now["seed"]:
        out.append(f"--seed differs (the sweep had {show(stored.get('seed'))}, this command "
                   f"{show(now['seed'])})")
    if stored.get("controllers") != now["controllers"]:
        out.append(f"--controllers differs (the sweep had {show(stored.get('controllers'))}, "
                   f"this command {show(now['controllers'])})")
    if not out and stored.get("scenario") != now["scenario"]:
        out.append(f"the scenario differs from the one the sweep ran (its content or its table "
                   f"files changed since; the sweep's scenario was {stored.get('name')!r})")
    return out


API_WORDS = {"--resume": "resume", "--overwrite": "overwrite=True", "--set": "overrides",
             "--duration": "duration", "--vary": "vary", "--samples": "samples",
             "--seed": "seed", "--controllers": "controllers"}
"""The command line's options as :func:`amplifier.sweep` names them, for its messages."""


def check(folder: Path, now: dict, option: str = "--resume", api: bool = False) -> None:
    """Refuse to resume ``folder`` with fingerprint ``now`` unless it is the same sweep.

    ``api``: the messages name :func:`amplifier.sweep`'s arguments instead of the options.

    Raises
    ------
    NotTheSameSweep
        One line per difference, each naming the folder and the option.
    """
    try:
        lines = [f"{folder}: {option}: not the same sweep: {d}; rerun with the sweep's own "
                 f"arguments, or --overwrite to start again"
                 for d in differences(read(folder, option), now)]
    except NotTheSameSweep as exc:
        lines = exc.problems
    if lines and api:
        for cli, word in API_WORDS.items():
            lines = [line.replace(cli, word) for line in lines]
    if lines:
        raise NotTheSameSweep(lines)

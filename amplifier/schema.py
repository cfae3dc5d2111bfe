"""Typed building blocks shared by the scenario schema and the controllers' configs.

Every model is strict (unknown keys are errors), frozen, and gives each field its unit in
``json_schema_extra={"unit": ...}`` so error messages can name it. Profiles follow the
profile table of docs/reference.md.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any, Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, PlainValidator, model_validator

from amplifier import profiles
from amplifier.scenario_errors import fmt, show
from amplifier.limits import MAX_TABLE_BYTES, MAX_TABLE_ROWS, InputTooLarge, read_limited


class Strict(BaseModel):
    """Base of every scenario section: unknown keys are errors, instances are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              validate_default=True)


def unit(u: str, description: str = "", **kw):
    """A ``Field`` whose unit (``u``) is recorded for error messages and the docs."""
    return Field(description=description, json_schema_extra={"unit": u}, **kw)


EQUILIBRIUM = "equilibrium"
"""The value of ``actuator.initial.p`` and ``human.motion.offset`` that asks for the closed
loop's static equilibrium, resolved when the run is assembled (:mod:`amplifier.equilibrium`)."""


def number_or_equilibrium(u: str = "", gt: float | None = None) -> Any:
    """The annotation of a finite number (``> gt`` if given, unit ``u``) or ``"equilibrium"``.

    A plain validator, so that an invalid value gets one message in the scenario's words
    (``must be > 0 Pa, got -1``; ``expected a number or 'equilibrium', got 'abc'``) rather
    than one per member of the union; booleans and numeric strings are refused (strict).
    """
    unit_text = f" {u}" if u and u not in ("1", "-") else ""

    def check(value: Any) -> float | str:
        if isinstance(value, str) and value == EQUILIBRIUM:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"expected a number or {EQUILIBRIUM!r}, got {show(value)}")
        if not math.isfinite(value):
            raise ValueError(f"must be a finite number, got {show(value)}")
        if gt is not None and not value > gt:
            raise ValueError(f"must be > {fmt(gt)}{unit_text}, got {show(value)}")
        return float(value)

    kind = Union[float, Literal["equilibrium"]]
    return Annotated[kind, PlainValidator(check, json_schema_input_type=kind)]


OffsetOrEquilibrium = number_or_equilibrium()
"""A profile's ``offset``: a finite number, or ``equilibrium`` (``human.motion.offset`` only)."""


class Constant(Strict):
    """``value`` at every t."""

    type: Literal["constant"]
    value: FiniteFloat


class Sine(Strict):
    """``offset + amplitude sin(2 pi frequency t + phase)``."""

    type: Literal["sine"]
    amplitude: FiniteFloat
    frequency: float = unit("Hz", "frequency", ge=0.0, allow_inf_nan=False)
    offset: OffsetOrEquilibrium = 0.0
    phase: float = unit("rad", "phase", default=0.0, allow_inf_nan=False)


class Step(Strict):
    """``before`` until ``time``, then ``after``."""

    type: Literal["step"]
    before: FiniteFloat = 0.0
    after: FiniteFloat
    time: float = unit("s", "switching time", ge=0.0, allow_inf_nan=False)


class Ramp(Strict):
    """Linear from ``start`` at ``t_start`` to ``end`` at ``t_end``, constant outside."""

    type: Literal["ramp"]
    start: FiniteFloat
    end: FiniteFloat
    t_start: float = unit("s", "ramp start", default=0.0, ge=0.0, allow_inf_nan=False)
    t_end: float = unit("s", "ramp end", ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _ordered(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end must be > t_start ({self.t_start} s), got {self.t_end}")
        return self


class Chirp(Strict):
    """Linear-frequency sweep from ``f0`` to ``f1`` Hz over ``duration`` s, then at ``f1``."""

    type: Literal["chirp"]
    amplitude: FiniteFloat
    f0: float = unit("Hz", "start frequency", ge=0.0, allow_inf_nan=False)
    f1: float = unit("Hz", "end frequency", ge=0.0, allow_inf_nan=False)
    duration: float = unit("s", "sweep duration", gt=0.0, allow_inf_nan=False)
    offset: OffsetOrEquilibrium = 0.0


class Table(Strict):
    """Linear interpolation of a CSV ``t,value`` file (relative to the scenario), held at the ends."""

    type: Literal["table"]
    file: str = Field(min_length=1, description="CSV file with columns t,value")


Profile = Annotated[Union[Constant, Sine, Step, Ramp, Chirp, Table], Field(discriminator="type")]
"""A time profile (docs/reference.md, profile table)."""


def table_path(base_dir: Path | None, file: str) -> Path:
    """The table ``file`` of a scenario in ``base_dir``; ``ValueError`` if it lies outside.

    The path is relative to the scenario's folder and must stay inside it once links are
    resolved: absolute paths and ``..`` escapes are refused (a scenario names its data, it
    does not reach into the rest of the file system).
    """
    root = Path(base_dir if base_dir is not None else ".").resolve()
    if Path(file).is_absolute():
        raise ValueError(f"table file {file!r}: an absolute path; give it relative to the "
                         f"scenario's folder")
    target = (root / file).resolve()
    if not target.is_relative_to(root):
        raise ValueError(f"table file {file!r} lies outside the scenario's folder (after "
                         f"resolving '..' and links); put it next to the scenario")
    return target


def read_table(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``t,value`` CSV (an optional header line); raise ``ValueError`` with the reason.

    Times must be finite and strictly increasing, and there must be at least one row. The
    file is read at most once per version (size and modification time): a scenario's
    validation and its run share the parse. A UTF-8 byte-order mark is ignored. Messages
    name the row and column, never the file's contents. At most
    :data:`~amplifier.limits.MAX_TABLE_BYTES` bytes and
    :data:`~amplifier.limits.MAX_TABLE_ROWS` rows.
    """
    path = Path(path)
    try:
        info = path.stat()
        key = (str(path.resolve()), info.st_ino, info.st_size, info.st_mtime_ns)
    except OSError as exc:
        raise ValueError(f"cannot read table file {path.name}: {exc.strerror or exc}") from None
    return _read_table_cached(key, path)


@functools.lru_cache(maxsize=4)
def _read_table_cached(key: tuple, path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        raw = read_limited(path, MAX_TABLE_BYTES, "table file")
    except (InputTooLarge, OSError) as exc:
        why = str(exc) if isinstance(exc, InputTooLarge) else (exc.strerror or str(exc))
        raise ValueError(f"cannot read table file {path.name}: {why}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path.name}: not UTF-8 text (at byte {exc.start})") from None
    del raw
    rows: list[tuple[float, float]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = line.split(",")
        if len(cells) != 2:
            raise ValueError(f"{path.name} line {lineno}: expected 2 columns t,value, got {len(cells)}")
        try:
            t = float(cells[0])
        except ValueError:
            if rows or lineno > 1:
                raise ValueError(f"{path.name} line {lineno}, column 1: not a number") from None
            continue  # the header
        try:
            v = float(cells[1])
        except ValueError:
            raise ValueError(f"{path.name} line {lineno}, column 2: not a number") from None
        if len(rows) >= MAX_TABLE_ROWS:
            raise ValueError(f"{path.name}: more than {MAX_TABLE_ROWS} rows (the limit of a "
                             f"table)")
        rows.append((t, v))
    if not rows:
        raise ValueError(f"{path.name}: the table is empty")
    t, v = np.array(rows).T
    del rows
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ValueError(f"{path.name}: non-finite numbers in the table")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"{path.name}: times must be strictly increasing, row {i + 2} has t = {t[i + 1]} after {t[i]}")
    t.flags.writeable = False
    v.flags.writeable = False
    return t, v


def encode_profile(profile: BaseModel, base_dir: Path | None = None) -> np.ndarray:
    """Encode a validated profile model into the flat array of :mod:`amplifier.profiles`."""
    data = profile.model_dump()
    kind = data.pop("type")
    if data.get("offset") == EQUILIBRIUM:
        raise ValueError("offset 'equilibrium' is resolved before the profile is encoded "
                         "(amplifier.equilibrium.resolve)")
    table = None
    if kind == "table":
        table = read_table(table_path(base_dir, data["file"]))
    return profiles.encode(kind, data, table)

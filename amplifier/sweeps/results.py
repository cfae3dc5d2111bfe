"""``results.csv`` (and ``results.parquet``): the rows of a sweep, written and read back.

Floats are written with ``repr`` (round-trip exact); an empty cell is a missing value.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Sequence



RESULT_COLUMNS = ("controller", "status", "passive", "passive_exergy", "passive_adiabatic",
                  "passive_isothermal", "min_margin", "force_rms_error", "air_mass_used",
                  "reason")
"""The columns after the varied paths, in order."""

FLOAT_COLUMNS = ("min_margin", "force_rms_error", "air_mass_used")
BOOL_COLUMNS = ("passive", "passive_exergy", "passive_adiabatic", "passive_isothermal")
STATUSES = ("ok", "failed", "invalid", "error")


def header(paths: Sequence[str]) -> list[str]:
    """The ``results.csv`` header for these varied paths."""
    return list(paths) + list(RESULT_COLUMNS)


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).split())  # one line per row


def format_row(row: dict, columns: Sequence[str]) -> list[str]:
    return [_cell(row.get(c)) for c in columns]


def parse_row(cells: dict, paths: Sequence[str]) -> dict:
    """A ``results.csv`` row read back: floats, booleans and ``None`` for empty cells."""
    out: dict = {}
    for key, text in cells.items():
        if text is None or text == "":
            out[key] = None
        elif key in paths or key in FLOAT_COLUMNS:
            out[key] = float(text)
        elif key in BOOL_COLUMNS:
            out[key] = text == "True"
        else:
            out[key] = text
    return out


def read_results(path: Path) -> tuple[list[str], list[dict]]:
    """``(header, rows)`` of a ``results.csv`` (a torn last line is ignored)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    head = next(reader, None)
    if head is None:
        return [], []
    paths = head[: len(head) - len(RESULT_COLUMNS)]
    rows = [parse_row(dict(zip(head, r)), paths) for r in reader if len(r) == len(head)]
    return head, rows


def key_of(values: Sequence[float], controller: str) -> tuple:
    """The resume key of a (variant, controller)."""
    return tuple(float(v) for v in values) + (controller,)


class ResultWriter:
    """``results.csv`` opened for appending rows one at a time, flushed after each."""

    def __init__(self, path: Path, columns: Sequence[str], append: bool):
        self.path = Path(path)
        self.columns = list(columns)
        if append and self.path.exists():
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):  # a row torn by a kill: drop it
                with open(self.path, "r+b") as fh:
                    fh.truncate(data.rfind(b"\n") + 1)
            self._fh = open(self.path, "a", newline="", encoding="utf-8")
            self._new = self.path.stat().st_size == 0
        else:
            self._fh = open(self.path, "w", newline="", encoding="utf-8")
            self._new = True
        self._csv = csv.writer(self._fh, lineterminator="\n")
        if self._new:
            self._csv.writerow(self.columns)
            self._fh.flush()

    def write(self, row: dict) -> None:
        self._csv.writerow(format_row(row, self.columns))
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def write_parquet(csv_path: Path, paths: Sequence[str]) -> Path | None:
    """``results.parquet`` beside ``results.csv``, streamed in batches; None without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {p: pa.float64() for p in paths}
    types.update({c: pa.float64() for c in FLOAT_COLUMNS})
    types.update({c: pa.bool_() for c in BOOL_COLUMNS})
    types.update({c: pa.string() for c in ("controller", "status", "reason")})
    out = Path(csv_path).with_suffix(".parquet")
    tmp = out.with_suffix(".parquet.tmp")
    reader = pacsv.open_csv(csv_path, convert_options=pacsv.ConvertOptions(
        column_types=types, strings_can_be_null=True, true_values=["True"],
        false_values=["False"]))
    with pq.ParquetWriter(tmp, reader.schema) as writer:
        for batch in reader:
            writer.write_batch(batch)
    os.replace(tmp, out)
    return out

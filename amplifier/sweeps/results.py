"""``results.csv`` (and ``results.parquet``): the rows of a sweep, written and read back.

A row is one (variant, controller): the variant's index (``variant``: its place in the grid,
last axis fastest, or the sample's number ``i``), the varied values, then
:data:`RESULT_COLUMNS`. Rows are appended as they finish; :func:`sort_results` puts the
finished file in variant order. Floats are written with ``repr`` (round-trip exact); an
empty cell is a missing value.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Sequence


INDEX_COLUMN = "variant"
"""The first column: the variant's index (0, 1, ...), the same for each controller."""

RESULT_COLUMNS = ("controller", "status", "passive", "c2", "min_margin", "max_generation",
                  "dominant_drain", "dominant_drain_J", "force_rms_error", "position_rms_error",
                  "air_mass_used", "exergy_residual", "passive_exergy", "passive_adiabatic",
                  "passive_isothermal", "inside_envelope", "reason")
"""The columns after the varied paths, in order (docs/reference.md, "The sweep folder"):
the numbers of a ``comparison.json`` row of the same names, energies J, forces N,
positions m, masses kg. ``dominant_drain`` is the budget's key of the worst violation's
largest drain and ``dominant_drain_J`` the J it took (both empty when passive;
docs/physics.md §8a, :mod:`amplifier.budget`). ``inside_envelope`` says whether the variant
stays inside its controller's declared operating envelope (empty where the controller
declares none; :func:`amplifier.envelope.check`)."""

FLOAT_COLUMNS = ("c2", "min_margin", "max_generation", "dominant_drain_J", "force_rms_error",
                 "position_rms_error", "air_mass_used", "exergy_residual")
BOOL_COLUMNS = ("passive", "passive_exergy", "passive_adiabatic", "passive_isothermal",
                "inside_envelope")
STATUSES = ("ok", "failed", "invalid", "error")


def header(paths: Sequence[str]) -> list[str]:
    """The ``results.csv`` header for these varied paths."""
    return [INDEX_COLUMN] + list(paths) + list(RESULT_COLUMNS)


def varied_paths(head: Sequence[str]) -> list[str]:
    """The varied paths of a ``results.csv`` header (between the index and the results)."""
    start = 1 if head and head[0] == INDEX_COLUMN else 0
    return list(head[start: len(head) - len(RESULT_COLUMNS)])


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
        elif key == INDEX_COLUMN:
            out[key] = int(text)
        elif key in paths or key in FLOAT_COLUMNS:
            out[key] = float(text)
        elif key in BOOL_COLUMNS:
            out[key] = text == "True"
        else:
            out[key] = text
    return out


class ResultsError(ValueError):
    """A ``results.csv`` that is not one a sweep wrote (exit code 2, one line naming it)."""


MAX_FIELD_CHARS = 100_000
"""Longest cell read back from ``results.csv``: a row is numbers, names and one reason of a
line, far shorter; a longer cell means the file is not one a sweep wrote."""


def read_results(path: Path) -> tuple[list[str], list[dict]]:
    """``(header, rows)`` of a ``results.csv`` (a torn last line is ignored).

    Opened without following links (:func:`amplifier.safe_files.open_regular`).

    Raises
    ------
    amplifier.safe_files.NotRegularFile
        ``path`` is a link, a FIFO, a socket or a device.
    ResultsError
        ``path`` is not UTF-8 text, not CSV, holds a cell longer than
        :data:`MAX_FIELD_CHARS`, a row of another length than the header, or a number
        column that holds no number.
    """
    from amplifier.safe_files import open_regular

    try:
        with open_regular(path, "rb") as f:
            data = f.read()
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); "
                           f"not a results file hpa wrote") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    limit = csv.field_size_limit()
    try:
        csv.field_size_limit(MAX_FIELD_CHARS)
        head = next(reader, None)
        if head is None:
            return [], []
        paths = varied_paths(head)
        rows = []
        for r in reader:
            if len(r) != len(head):  # a sweep writes whole rows (a torn last one is cut)
                raise ResultsError(f"{path}:{reader.line_num}: a row of {len(r)} cells under "
                                   f"a header of {len(head)}; not a results file hpa wrote")
            rows.append(parse_row(dict(zip(head, r)), paths))
    except csv.Error as exc:
        raise ResultsError(f"{path}:{reader.line_num}: {exc}; not a results file hpa "
                           f"wrote") from None
    except ValueError as exc:  # a number column that does not hold a number
        raise ResultsError(f"{path}:{reader.line_num}: {exc}; not a results file hpa "
                           f"wrote") from None
    finally:
        csv.field_size_limit(limit)
    return head, rows


def sort_results(path: Path, controllers: Sequence[str]) -> None:
    """Rewrite ``results.csv`` in variant order, each variant's rows in the order of
    ``controllers`` (others after them, by name), atomically; the rows themselves are kept
    as written (byte for byte), a torn last line is dropped."""
    from amplifier import report
    from amplifier.safe_files import open_regular

    path = Path(path)
    with open_regular(path, "rb") as f:  # never through a link, never a FIFO
        text = f.read().decode("utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    lines = text.splitlines(keepends=True)
    if not lines:
        return
    head = next(csv.reader([lines[0]]))
    if not head or head[0] != INDEX_COLUMN:
        return
    at = head.index("controller")
    rank = {c: i for i, c in enumerate(controllers)}

    def key(line: str):
        cells = next(csv.reader([line]))
        name = cells[at] if len(cells) > at else ""
        try:
            return int(cells[0]), rank.get(name, len(rank)), name
        except (ValueError, IndexError):
            raise ResultsError(f"{path}: a row without a variant index ({line.strip()[:40]!r}); "
                               f"not a results file hpa wrote") from None

    body = sorted(lines[1:], key=key)  # stable: a repeated (variant, controller) keeps its order
    report.write_text_atomic(path, lines[0] + "".join(body))


def key_of(values: Sequence[float], controller: str) -> tuple:
    """The resume key of a (variant, controller)."""
    return tuple(float(v) for v in values) + (controller,)


class ResultWriter:
    """``results.csv`` opened for appending rows one at a time, flushed after each.

    A new file is created exclusively (:func:`amplifier.safe_files.create_new`), an existing
    one (``append``) opened without following links
    (:func:`amplifier.safe_files.open_regular`): a link, FIFO or device in its place is
    refused before anything is written.
    """

    def __init__(self, path: Path, columns: Sequence[str], append: bool):
        from amplifier.safe_files import create_new, open_regular

        self.path = Path(path)
        self.columns = list(columns)
        if append and os.path.lexists(self.path):
            with open_regular(self.path, "r+b") as fh:
                data = fh.read()
                if data and not data.endswith(b"\n"):  # a row torn by a kill: drop it
                    fh.truncate(data.rfind(b"\n") + 1)
            self._fh = open_regular(self.path, "a", newline="")
            self._new = os.fstat(self._fh.fileno()).st_size == 0
        else:
            if os.path.lexists(self.path):
                os.unlink(self.path)  # the name itself (a link is removed, not followed)
            self._fh = os.fdopen(create_new(self.path), "w", newline="", encoding="utf-8")
            self._new = True
        self._csv = csv.writer(self._fh, lineterminator="\n")
        if self._new:
            self._csv.writerow(self.columns)
            self._fh.flush()

    def write(self, row: dict) -> None:
        from amplifier.output import naming

        with naming(self.path):  # a full disk names results.csv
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
    types = {INDEX_COLUMN: pa.int64()}
    types.update({p: pa.float64() for p in paths})
    types.update({c: pa.float64() for c in FLOAT_COLUMNS})
    types.update({c: pa.bool_() for c in BOOL_COLUMNS})
    types.update({c: pa.string() for c in ("controller", "status", "dominant_drain", "reason")})
    from amplifier.report import write_atomic
    from amplifier.safe_files import open_regular

    def write(sink) -> None:
        with open_regular(csv_path, "rb") as source:
            reader = pacsv.open_csv(source, convert_options=pacsv.ConvertOptions(
                column_types=types, strings_can_be_null=True, true_values=["True"],
                false_values=["False"]))
            with pq.ParquetWriter(sink, reader.schema) as writer:
                for batch in reader:
                    writer.write_batch(batch)

    # a temporary created exclusively, never through a link, then renamed into place
    return write_atomic(Path(csv_path).with_suffix(".parquet"), write, binary=True)

"""Limits on what a scenario may ask for, and a file reader that never reads past them.

Every limit has its own message naming the file, the field or the option
(docs/troubleshooting.md, "Limits"). They keep hostile or mistaken input (``/dev/zero``
as a scenario, ``duration: 1e9``, 300 nested controllers) from running out of memory or
time: the input is refused at validation, before anything is simulated or written.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

MAX_SCENARIO_BYTES = 1 << 20
"""Largest scenario file, bytes (1 MiB)."""

MAX_TABLE_BYTES = 16 << 20
"""Largest table (CSV) file, bytes (16 MiB)."""

MAX_TABLE_ROWS = 1_000_000
"""Most rows in one table file."""

MAX_YAML_DEPTH = 32
"""Deepest nesting of mappings and lists in a scenario's YAML."""

MAX_YAML_LIST = 1000
"""Most entries in any one YAML list (counted while parsing, before alias expansion)."""

MAX_ENVIRONMENTS = 64
"""Most entries in ``environment`` (and in ``controllers``)."""

MAX_CONTROLLER_DEPTH = 8
"""Deepest nesting of wrapped controllers (``energy_tank`` around ``energy_tank`` ...)."""

MAX_SET_PARTS = 16
"""Most dotted parts in a ``--set`` path."""

MAX_NAME_LENGTH = 100
"""Longest scenario ``name``, characters (it names the run folder)."""

MAX_OUTPUT_SAMPLES = 20_000_000
"""Most output samples a run may ask for: ``simulation.duration * simulation.output_rate``."""

MAX_CONTROL_STEPS = 1_000_000_000
"""Most control (hold) intervals a run may ask for: ``duration * control_rate``, or
``duration / 1e-4 s`` with continuous control."""

CONTINUOUS_CONTROL_RATE = 1.0e4
"""Control rate, Hz, that continuous control (``control_rate: null``) runs at: the
inverse of :data:`amplifier.simulation.CONTINUOUS_PERIOD` (a test keeps them equal)."""

MAX_DELAY_SAMPLES = 1_000_000
"""Longest sensor delay buffer, samples: ``sensors.delay * control_rate``."""

BYTES_PER_OUTPUT_SAMPLE = 8 * 40
"""Rough memory (and disk) per output sample, bytes: about 40 float64 columns."""


def size_words(n_bytes: float) -> str:
    """A byte count for people: ``6.4 GB``, ``320 TB``."""
    for unit, scale in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}" if n_bytes < 1e21 else "more than 1000 EB"
    return f"{n_bytes / 1e3:.3g} kB"


MIN_SPOOL_LAG = 1.0e-6
"""Smallest non-zero ``valve.time_constant``, s: a shorter lag is stiff beyond what the
explicit integrator can step in a hold interval (docs/physics.md §9); 0 is the ideal spool."""

MAX_VARIANTS = 1_000_000
"""Most variants in one sweep (the product of the ``--vary`` counts times controllers)."""


class InputTooLarge(ValueError):
    """A file larger than its limit, or not a regular file."""


def read_limited(path: Path, limit: int, what: str) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, never reading more.

    Parameters
    ----------
    path : Path
        The file; a FIFO, a device or a folder is refused without blocking or reading.
    limit : int
        Largest size accepted, bytes.
    what : str
        What the file is, for messages ("scenario file", "table file").

    Returns
    -------
    bytes

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    InputTooLarge
        If it is not a regular file or holds more than ``limit`` bytes.
    OSError
        If it cannot be opened or read.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise InputTooLarge(f"is a folder, not a {what}")
        if not stat.S_ISREG(info.st_mode):
            raise InputTooLarge(f"not a regular file (a device, FIFO or socket): a {what} "
                                f"must be a plain file")
        if info.st_size > limit:
            raise InputTooLarge(f"the {what} is {info.st_size} bytes, more than the limit "
                                f"of {limit} bytes ({limit >> 20} MiB)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(limit + 1)
    finally:
        os.close(fd)
    if len(data) > limit:
        raise InputTooLarge(f"the {what} is more than the limit of {limit} bytes "
                            f"({limit >> 20} MiB)")
    return data

"""Time profiles (constant, sine, step, ramp, chirp, table) as flat float arrays.

A profile is encoded once by :func:`encode` into a ``float64`` array and evaluated by
:func:`evaluate`, a pure function of ``(code, t)`` that a compiled integrator can call.
Layout: ``[kind, p0, p1, p2, p3, p4, n, t_1..t_n, v_1..v_n]`` (the table points only for
``table``). Units are those of the quantity profiled (m, N, or the dimensionless valve
command); frequencies are in Hz, times in s, phases in rad.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

CONSTANT, SINE, STEP, RAMP, CHIRP, TABLE = range(6)
KINDS = {"constant": CONSTANT, "sine": SINE, "step": STEP, "ramp": RAMP, "chirp": CHIRP,
         "table": TABLE}
HEADER = 7


def encode(kind: str, params: Mapping[str, Any], table: tuple[np.ndarray, np.ndarray] | None = None
           ) -> np.ndarray:
    """Encode a profile given its ``kind`` name and keys (docs/reference.md, profile table).

    ``table`` holds the ``(t, value)`` arrays of a ``table`` profile, already read.
    """
    k = KINDS[kind]
    p = [0.0] * 5
    if k == CONSTANT:
        p[0] = params["value"]
    elif k == SINE:
        p[:4] = [params["amplitude"], params["frequency"], params.get("offset", 0.0),
                 params.get("phase", 0.0)]
    elif k == STEP:
        p[:3] = [params.get("before", 0.0), params["after"], params["time"]]
    elif k == RAMP:
        p[:4] = [params["start"], params["end"], params.get("t_start", 0.0), params["t_end"]]
    elif k == CHIRP:
        p[:5] = [params["amplitude"], params["f0"], params["f1"], params["duration"],
                 params.get("offset", 0.0)]
    tt, vv = (np.empty(0), np.empty(0)) if table is None else table
    return np.concatenate([[float(k)], np.asarray(p, float), [float(len(tt))],
                           np.asarray(tt, float), np.asarray(vv, float)])


def evaluate(code: np.ndarray, t: float):
    """Value and time derivative ``(f(t), df/dt)`` of an encoded profile at ``t`` s.

    sine: ``offset + amplitude sin(2 pi f t + phase)``; step: ``before`` until ``time``, then
    ``after`` (derivative 0); ramp: linear from ``start`` at ``t_start`` to ``end`` at
    ``t_end``, constant outside; chirp: ``offset + amplitude sin(2 pi (f0 t + (f1-f0)
    t^2/(2 duration)))`` for ``t <= duration``, continuing at ``f1`` after; table: linear
    interpolation, held at the ends.
    """
    k = int(code[0])
    if k == CONSTANT:
        return code[1], 0.0
    if k == SINE:
        a, f, off, ph = code[1], code[2], code[3], code[4]
        w = 2.0 * math.pi * f
        return off + a * math.sin(w * t + ph), a * w * math.cos(w * t + ph)
    if k == STEP:
        return (code[1], 0.0) if t < code[3] else (code[2], 0.0)
    if k == RAMP:
        y0, y1, t0, t1 = code[1], code[2], code[3], code[4]
        if t <= t0:
            return y0, 0.0
        if t >= t1:
            return y1, 0.0
        slope = (y1 - y0) / (t1 - t0)
        return y0 + slope * (t - t0), slope
    if k == CHIRP:
        a, f0, f1, dur, off = code[1], code[2], code[3], code[4], code[5]
        if t <= dur:
            phase = 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / dur)
            freq = f0 + (f1 - f0) * t / dur
        else:
            phase = 2.0 * math.pi * (0.5 * (f0 + f1) * dur + f1 * (t - dur))
            freq = f1
        return off + a * math.sin(phase), a * 2.0 * math.pi * freq * math.cos(phase)
    n = int(code[6])
    ts = code[HEADER:HEADER + n]
    vs = code[HEADER + n:HEADER + 2 * n]
    if t <= ts[0]:
        return vs[0], 0.0
    if t >= ts[n - 1]:
        return vs[n - 1], 0.0
    i = int(np.searchsorted(ts, t, side="right")) - 1
    slope = (vs[i + 1] - vs[i]) / (ts[i + 1] - ts[i])
    return vs[i] + slope * (t - ts[i]), slope

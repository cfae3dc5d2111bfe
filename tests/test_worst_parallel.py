"""``hpa worst`` with its default parallelism (one process per core).

Differential evolution with deferred updating evaluates a whole generation at once; the
search sends it to the process pool in batches and must get the same scores, in the same
order, as one process does. So the default ``--jobs`` run and a ``--jobs 1`` run with the
same seed write the same history and the same worst case.
"""

from __future__ import annotations

import json

from amplifier import cli

ARGS = ["worst", "wall-contact", "--vary", "human.damping=0:200",
        "--vary", "controller.rho=2:12", "--budget", "12", "--seed", "3",
        "--duration", "0.2", "--no-progress"]


def _history(doc: dict) -> list[tuple]:
    return [(tuple(sorted(h["values"].items())), h["status"], h["min_margin"])
            for h in doc["history"]]


def test_worst_default_jobs_runs_and_matches_one_process(tmp_path, capsys):
    code = cli.main(ARGS + ["--out", str(tmp_path / "parallel")])  # default --jobs
    out = capsys.readouterr()
    assert code in (0, 1), out.err
    doc = json.loads((tmp_path / "parallel" / "worst.json").read_text())
    assert doc["evaluations"] == len(doc["history"]) <= 12
    assert all(h["status"] == "ok" for h in doc["history"])
    assert code == 0  # ran, whatever the verdict

    assert cli.main(ARGS + ["--jobs", "1", "--out", str(tmp_path / "serial")]) == code
    serial = json.loads((tmp_path / "serial" / "worst.json").read_text())
    assert _history(doc) == _history(serial)
    assert doc["worst"]["values"] == serial["worst"]["values"]

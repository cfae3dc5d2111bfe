"""Point the project's citations at its own documents.

The code, the tests, the README, ``docs/*.md`` and the bundled scenarios' comments cite the
physics and the public contract as ``PHYSICS.md §N`` and ``CONTRACT.md``, two documents that
were kept outside the project. The project's own are ``docs/physics.md`` (same section
numbers) and ``docs/reference.md``. This script rewrites, in place:

- ``PHYSICS.md`` -> ``docs/physics.md`` (so ``PHYSICS.md §6a`` -> ``docs/physics.md §6a``);
- ``CONTRACT.md`` -> ``docs/reference.md``;
- the README's "(kept beside the project; ...)" note about the outside file is dropped.

It is idempotent (a second run changes nothing), touches only ``*.py``, ``*.md``, ``*.yaml``
and ``*.yml`` files under the project's own folders (never ``.git``, ``.ci``, build output or
run folders), and leaves the ``../shared`` paths of ``.ci/run`` alone.

Usage, from anywhere::

    python docs/cite.py [ROOT]            # rewrite; ROOT defaults to this clone
    python docs/cite.py --check [ROOT]    # list what would change, exit 1 if anything would
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

RULES: tuple[tuple[re.Pattern, str], ...] = (
    (re.compile(r"\(kept beside the project;\s+"), "("),
    (re.compile(r"(?<![\w/.-])PHYSICS\.md of the project"), "docs/physics.md"),
    (re.compile(r"(?<![\w/.-])PHYSICS\.md"), "docs/physics.md"),
    (re.compile(r"(?<![\w/.-])CONTRACT\.md"), "docs/reference.md"),
)
"""``(pattern, replacement)``, applied in order. No replacement matches a pattern again."""

FOLDERS = ("amplifier", "controllers", "benchmarks", "tests", "scenarios", "docs")
"""Folders searched (recursively), besides the top-level ``README.md``."""

SUFFIXES = (".py", ".md", ".yaml", ".yml")

SKIP_PARTS = {".git", ".ci", "build", "dist", "runs", "__pycache__", ".venv", "venv",
              ".pytest_cache", ".hypothesis"}

HERE = Path(__file__).resolve()
KEEP = ("docs/cite.py", "tests/test_docs.py")
"""Files that name the outside documents on purpose, as the patterns they look for."""


def files(root: Path) -> list[Path]:
    """The project files this script may rewrite, sorted."""
    found = [root / "README.md"] if (root / "README.md").is_file() else []
    for folder in FOLDERS:
        base = root / folder
        if not base.is_dir():
            continue
        for path in base.rglob("*"):
            rel = path.relative_to(root)
            if (path.suffix in SUFFIXES and path.is_file() and not path.is_symlink()
                    and not SKIP_PARTS.intersection(rel.parts)
                    and not any(part.endswith(".egg-info") for part in rel.parts)
                    and rel.as_posix() not in KEEP):
                found.append(path)
    return sorted(set(found))


def rewrite(text: str) -> tuple[str, int]:
    """``text`` with every rule applied, and how many replacements were made."""
    total = 0
    for pattern, replacement in RULES:
        text, n = pattern.subn(replacement, text)
        total += n
    return text, total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Rewrite PHYSICS.md / CONTRACT.md citations to "
                                            "docs/physics.md / docs/reference.md.")
    p.add_argument("root", nargs="?", type=Path, default=HERE.parents[1],
                   help="top of the clone (default: the one holding this script)")
    p.add_argument("--check", action="store_true",
                   help="change nothing; list what would change, exit 1 if anything would")
    args = p.parse_args(argv)
    root = args.root.resolve()
    changed = 0
    for path in files(root):
        try:
            with open(path, encoding="utf-8", newline="") as f:
                old = f.read()
        except UnicodeDecodeError:
            continue
        new, n = rewrite(old)
        if n == 0:
            continue
        changed += 1
        print(f"{path.relative_to(root)}: {n} citation(s)")
        if not args.check:
            with open(path, "w", encoding="utf-8", newline="") as f:
                f.write(new)
    verb = "would change" if args.check else "changed"
    print(f"{verb} {changed} file(s)", file=sys.stderr)
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Refuse a source file a person cannot read in one sitting: more than MAX_LINES lines.

Checks the files git tracks (and the untracked ones it does not ignore) that end in .py, .rs,
.js, .html or .css; a generated file (its first lines say "generated ... do not edit") is left
out. Exits 1 naming each file over the limit and its length, 0 otherwise.

Run: ``python tools/file_sizes.py`` from the checkout's root (``make lint`` does).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

MAX_LINES = 500
SUFFIXES = {".py", ".rs", ".js", ".html", ".css"}


def sources(root: Path) -> list[Path]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout.splitlines()  # fmt: skip
    return [root / p for p in listed if Path(p).suffix in SUFFIXES and (root / p).is_file()]


def generated(text: str) -> bool:
    head = "\n".join(text.splitlines()[:3]).lower()
    return "generated" in head and "do not edit" in head


def main() -> int:
    root = Path.cwd()
    over = []
    for path in sources(root):
        text = path.read_text(encoding="utf-8", errors="replace")
        lines = text.count("\n") + (not text.endswith("\n") and bool(text))
        if lines > MAX_LINES and not generated(text):
            over.append(f"{path.relative_to(root)}: {lines} lines (at most {MAX_LINES})")
    for line in over:
        print(line, file=sys.stderr)
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())

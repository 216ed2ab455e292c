"""Every generated table of the README and docs/, rewritten from the committed result JSONs.

    python scripts/report/report.py            # rewrite each block in place
    python scripts/report/report.py --check    # exit 1 naming each block that differs from what its command prints

A block is the text between `<!-- NAME: COMMAND -->` and `<!-- /NAME -->` in README.md or docs/*.md;
COMMAND (a script of scripts/ and its arguments, run from the repository root) prints its markdown
from the JSONs alone, so a number in a block is the number its JSON holds (tests/test_report.py).
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"(<!-- ([\w-]+): (.+?) -->\n)(.*?)(<!-- /\2 -->)", re.S)


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def generate(command: str) -> str:
    """What COMMAND prints, its markdown only (tables and the blank lines between them)."""
    argv = shlex.split(command)
    if argv[:1] != ["python"] or not argv[1:2] or not argv[1].startswith("scripts/"):
        raise SystemExit(f"report: a block's command must be `python scripts/...`, got {command!r}")
    out = subprocess.run(
        [sys.executable, *argv[1:]], cwd=ROOT, capture_output=True, text=True, check=True, timeout=300
    ).stdout
    lines = [line for line in out.splitlines() if line.startswith("|") or not line.strip()]
    return "\n".join(lines).strip() + "\n"


def render(text: str) -> tuple[str, list[str]]:
    """The page with every block regenerated, and the names of the blocks that changed."""
    changed = []

    def fill(m: re.Match) -> str:
        new = generate(m.group(3))
        if new != m.group(4):
            changed.append(m.group(2))
        return m.group(1) + new + m.group(5)

    return BLOCK.sub(fill, text), changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block differs")
    args = ap.parse_args(argv)
    drift = []
    for page in pages():
        text = page.read_text()
        new, changed = render(text)
        drift += [f"{page.relative_to(ROOT)}: {name}" for name in changed]
        if changed and not args.check:
            page.write_text(new)
    for line in drift:
        print(("differs: " if args.check else "rewrote: ") + line)
    return 1 if drift and args.check else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Print one of the README's commands, verbatim, so that CI runs exactly what a user reads.

``python3 .ci/readme_command.py tests`` prints the command of the code block that follows
the README paragraph announcing the tests ("The tests (exactly what CI runs ..."); ``main``
prints the first code block (the main job). Exits 1 if the README no longer has it.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def blocks(text: str) -> list[tuple[int, str]]:
    """(offset, body) of every fenced code block without a language tag."""
    return [(m.start(), m.group(1).strip()) for m in re.finditer(r"^```\n(.*?)^```$", text,
                                                                 re.M | re.S)]


def main() -> int:
    which = sys.argv[1] if len(sys.argv) > 1 else "tests"
    text = README.read_text()
    found = blocks(text)
    if which == "main":
        chosen = found[0][1] if found else None
    else:
        anchor = text.find("The tests (exactly what CI runs")
        chosen = next((b for off, b in found if off > anchor), None) if anchor >= 0 else None
    if not chosen:
        print(f"README.md has no {which} command block", file=sys.stderr)
        return 1
    print(chosen)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Refresh the claims and task tables of README.md from a ``metrics.json``.

Usage: ``python tools/update_readme.py results/metrics.json`` (after ``wipservo reproduce``).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from wipservo.experiments.reproduce import claims_table, task_table

README = Path(__file__).resolve().parents[1] / "README.md"


def replace_section(text: str, name: str, body: str) -> str:
    """Replace what lies between ``<!-- name -->`` and ``<!-- /name -->``."""
    pattern = re.compile(rf"(<!-- {name} -->\n).*?(<!-- /{name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"README.md has no <!-- {name} --> section")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main(argv: list[str]) -> int:
    """Entry point."""
    if len(argv) != 1:
        print(__doc__)
        return 2
    metrics = json.loads(Path(argv[0]).read_text())
    text = README.read_text()
    text = replace_section(text, "claims", claims_table(metrics["claims"]))
    text = replace_section(text, "task", task_table(metrics["task_metrics"]))
    README.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

"""Which bad-input cases would stop being exit 2 once plain ``ValueError`` is no longer
bad input (issue 23 item 8).

Usage: ``python tools/strict_input_errors.py``. Runs every row of
``tests/test_bad_input.BAD_INPUT`` with ``wipservo.cli._errors.LEGACY_VALUEERROR_IS_INPUT``
set to false and prints each row that does not exit 2 (its exit code, command and first
line), then the count. When it prints ``0 of N``, every validation raises
:class:`wipservo.errors.InputError` and the switch can go to false.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    """Print the rows that are not exit 2 in strict mode; return their count."""
    import test_bad_input as t
    from wipservo.cli import _errors

    tmp = Path(tempfile.mkdtemp(prefix="wipservo-strict-"))
    files = t._files(tmp)
    files["tmp"] = str(tmp)
    _errors.LEGACY_VALUEERROR_IS_INPUT = False
    pending = 0
    for _cls, args, _word in t.BAD_INPUT:
        res = t.invoke(*t._fill(args, files))
        if res.exit_code != 2:
            pending += 1
            first = (res.stderr.strip().splitlines() or [""])[0]
            print(f"exit {res.exit_code}: {' '.join(args)[:70]} | {first[:160]}")
    print(f"{pending} of {len(t.BAD_INPUT)} rows not exit 2 with the switch off")
    return pending


if __name__ == "__main__":
    main()

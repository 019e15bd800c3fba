"""Runs the test subset of subset.txt with pytest: `python run_subset.py [PYTEST ARGS]`, from the
repository's root. tests/python/test_windows.py runs it under wine with the Windows CPython;
read_subset() is its reader of the list (so the two never disagree).

The list is read here rather than passed as arguments, so that no test id goes through a Windows
command line. pytest's report is written with unencodable characters escaped: a Windows
CPython's pipes use the ANSI code page (cp1252), and a failure message in another script must
not end the run before its summary.
"""

from __future__ import annotations

import sys
from pathlib import Path

SUBSET = Path(__file__).with_name("subset.txt")


def read_subset(path: Path = SUBSET) -> tuple[list[str], dict[str, str]]:
    """(the test files, {deselected node id prefix: why}); ValueError naming the line where a
    deselection has no "# why: ..." line before it, or a line is neither."""
    files: list[str] = []
    deselected: dict[str, str] = {}
    why = ""
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        text = line.strip()
        if text.startswith("# why:"):
            why = text[len("# why:"):].strip()
        elif text.startswith("- "):
            if not why:
                raise ValueError(f"{path}:{number}: a deselection needs a '# why: ...' line "
                                 f"before it")
            deselected[text[2:].strip()] = why
            why = ""
        elif text.startswith("#") or not text:
            continue
        else:
            name = text.split("#", 1)[0].strip()
            if not name.endswith(".py") or "::" in name:
                raise ValueError(f"{path}:{number}: expected a test file, got {name!r}")
            files.append(name)
    return files, deselected


def main(argv: list[str]) -> int:
    import pytest

    for stream in (sys.stdout, sys.stderr):
        stream.reconfigure(errors="backslashreplace")
    files, deselected = read_subset()
    args = [*files, *(f"--deselect={node}" for node in deselected), *argv]
    return int(pytest.main(args))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

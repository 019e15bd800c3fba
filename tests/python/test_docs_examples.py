"""The runnable examples in README.md and docs/**/*.md run and print what the page shows.

The convention (doc_blocks.py; docs/developing.md tells writers): a ```python block directly
under a line `<!-- run -->` runs; a ```text block directly under `<!-- output -->` after it is
its expected stdout. One page's blocks run in order in one namespace, in a subprocess with a
fresh temporary directory as its working directory, importing the handsculpt this test process
imports (PYTHONPATH is passed on). A failure names the page and the block's line.
"""

from __future__ import annotations

import difflib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import doc_blocks
import handsculpt
from doc_blocks import Block, MarkError, find_blocks

ROOT = Path(__file__).resolve().parents[2]
RUNNER = Path(doc_blocks.__file__).resolve()
# Seconds for one page's blocks: examples are meant to run in a second or two.
PAGE_TIMEOUT = 120


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _name(path: Path) -> str:
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def page_failures(blocks: list[Block], cwd: Path) -> list[str]:
    """Runs one page's blocks (doc_blocks.py in a subprocess, in `cwd`) and describes each
    block that raised or printed other than its output block, as 'page:line: what'."""
    if not blocks:
        return []
    # This interpreter and PYTHONPATH, so the blocks import the handsculpt these tests do; its
    # folders made absolute, as the blocks run elsewhere (PYTHONPATH=python is a usual one).
    # -P keeps the runner's own folder (tests/python) off the blocks' sys.path.
    env = dict(os.environ)
    if env.get("PYTHONPATH"):
        env["PYTHONPATH"] = os.pathsep.join(
            os.path.abspath(p) for p in env["PYTHONPATH"].split(os.pathsep) if p)
    done = subprocess.run(
        [sys.executable, "-P", str(RUNNER)], input=doc_blocks.blocks_as_json(blocks),
        capture_output=True, text=True, cwd=cwd, env=env, timeout=PAGE_TIMEOUT, check=False)
    if done.returncode != 0:
        return [f"{blocks[0].page}: the runner failed ({done.returncode}): {done.stderr}"]
    failures = []
    for block, result in zip(blocks, json.loads(done.stdout)):
        where = f"{block.page}:{block.line}"
        if "error" in result:
            failures.append(f"{where}: the block raised\n{result['error']}")
        elif block.expected is not None and result["stdout"] != block.expected:
            diff = difflib.unified_diff(
                block.expected.splitlines(), result["stdout"].splitlines(),
                f"shown (line {block.expected_line})", "printed", lineterm="")
            failures.append(f"{where}: prints other than its output block\n" + "\n".join(diff))
    return failures


@pytest.mark.parametrize("page", pages(), ids=_name)
def test_page_examples_run_and_print_what_is_shown(page: Path, tmp_path: Path) -> None:
    failures = page_failures(find_blocks(page, _name(page)), tmp_path)
    assert not failures, "\n\n".join(failures)


def test_the_developing_page_has_runnable_examples() -> None:
    """The convention's own examples are found (a parser that finds nothing passes all pages)."""
    blocks = find_blocks(ROOT / "docs" / "developing.md", "docs/developing.md")
    assert len(blocks) >= 2
    assert all(b.expected for b in blocks)


# --- the check fails on bad pages (each planted in a temporary page) --------------------------

GOOD = """# A page

<!-- run -->
```python
total = sum(range(4))
print("total", total)
```

<!-- output -->
```text
total 6
```

<!-- run -->
```python
print(total * 2)
```
<!-- output -->
```text
{second}
```
"""


def _planted(tmp_path: Path, text: str) -> list[Block]:
    page = tmp_path / "page.md"
    page.write_text(text, encoding="utf-8")
    return find_blocks(page, "planted.md")


def test_a_right_page_passes_and_shares_its_namespace(tmp_path: Path) -> None:
    blocks = _planted(tmp_path, GOOD.format(second=12))
    assert [(b.line, b.expected_line) for b in blocks] == [(5, 11), (16, 20)]
    assert page_failures(blocks, tmp_path) == []


def test_a_wrong_output_fails_naming_page_and_line(tmp_path: Path) -> None:
    failures = page_failures(_planted(tmp_path, GOOD.format(second=13)), tmp_path)
    assert len(failures) == 1
    assert failures[0].startswith("planted.md:16: prints other than its output block")
    assert "-13" in failures[0] and "+12" in failures[0]


def test_a_raising_block_fails_with_the_pages_line(tmp_path: Path) -> None:
    text = GOOD.format(second=12).replace("print(total * 2)", "x = 1\nprint(totl * 2)")
    failures = page_failures(_planted(tmp_path, text), tmp_path)
    assert len(failures) == 1
    assert failures[0].startswith("planted.md:16: the block raised")
    # The traceback points at the page's own line of the bad name.
    assert 'File "planted.md", line 17' in failures[0] and "NameError" in failures[0]


def test_markers_inside_other_blocks_are_text(tmp_path: Path) -> None:
    text = ("````markdown\n<!-- run -->\n```python\nraise SystemExit(1)\n```\n````\n\n"
            "~~~\n<!-- output -->\n~~~\n\n" + GOOD.format(second=12))
    blocks = _planted(tmp_path, text)
    assert [b.line for b in blocks] == [5 + 11, 16 + 11]  # GOOD's lines, 11 further down
    assert page_failures(blocks, tmp_path) == []


def test_a_block_in_a_list_item_runs_dedented(tmp_path: Path) -> None:
    text = ("1. A step:\n\n   <!-- run -->\n   ```python\n   if True:\n       print('a')\n   ```\n"
            "   <!-- output -->\n   ```text\n   a\n   ```\n")
    blocks = _planted(tmp_path, text)
    assert blocks[0].expected == "a\n"
    assert page_failures(blocks, tmp_path) == []


def test_blocks_import_this_processs_handsculpt_and_not_the_tests(tmp_path: Path) -> None:
    text = ("<!-- run -->\n```python\nimport handsculpt, importlib.util\n"
            "print(handsculpt.__file__)\nprint(importlib.util.find_spec('doc_blocks'))\n```\n")
    blocks = _planted(tmp_path, text)
    blocks[0].expected = f"{handsculpt.__file__}\nNone\n"
    assert page_failures(blocks, tmp_path) == []


def test_blocks_run_in_a_fresh_directory(tmp_path: Path) -> None:
    text = "<!-- run -->\n```python\nimport os\nprint(os.listdir('.'))\n```\n"
    run_in = tmp_path / "fresh"
    run_in.mkdir()
    blocks = _planted(tmp_path, text)
    blocks[0].expected = "[]\n"
    assert page_failures(blocks, run_in) == []


@pytest.mark.parametrize("text, message", [
    ("<!-- run -->\n\n```python\nprint(1)\n```\n", "planted.md:1: <!-- run --> must be directly"),
    ("<!-- run -->\n```python\nprint(1)\n", "planted.md:2: the block opened here is never"),
    ("<!-- run -->\n```python\nprint(1)\n```\n<!-- output -->\n```\n1\n```\n",
     "planted.md:5: <!-- output --> must be directly above a ```text block"),
    ("```python\nprint(1)\n```\n<!-- output -->\n```text\n1\n```\n",
     "planted.md:4: <!-- output --> without a runnable block above"),
], ids=["run-mark-apart", "unclosed", "output-not-text", "output-alone"])
def test_a_misplaced_marker_is_an_error(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(MarkError, match="^" + re.escape(message)):
        _planted(tmp_path, text)

"""The runnable examples of the README and the manual: finding them, and running one page's.

A fenced ```python block whose line above is `<!-- run -->` is runnable. When the block is
followed (blank lines aside) by a line `<!-- output -->` and a fenced ```text block, that block
is what the code must print. The blocks of one page run in order in one namespace (a later block
may use an earlier one's names), in a fresh temporary directory as the working directory.

Run as a script (test_docs_examples.py does, in a subprocess, so that a block cannot touch the
test process), it reads a page's blocks as JSON on stdin and writes, as JSON on stdout, each
block's printed text, or the traceback that stopped the page.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import textwrap
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

RUN_MARK = "<!-- run -->"
OUTPUT_MARK = "<!-- output -->"


class MarkError(ValueError):
    """A marker that is not where the convention puts it (names the page and line)."""


@dataclass
class Block:
    """One runnable block: `line` is the 1-based line of its first code line in `page`."""

    page: str
    line: int
    source: str
    expected: str | None = None  # the output block's text, None where the block shows none
    expected_line: int | None = None


def _fence(line: str) -> str:
    """The fence that `line` opens (``` or ~~~, three or more), or ''."""
    stripped = line.strip()
    char = stripped[:1]
    if char not in ("`", "~"):
        return ""
    fence = stripped[: len(stripped) - len(stripped.lstrip(char))]
    return fence if len(fence) >= 3 else ""


def _fence_body(lines: list[str], start: int, page: str) -> tuple[list[str], int]:
    """The lines of the fenced block whose opening fence is lines[start], and the index of its
    closing fence (the same character, at least as many times, alone on its line)."""
    fence = _fence(lines[start])
    for end in range(start + 1, len(lines)):
        closing = lines[end].strip()
        if closing.startswith(fence) and set(closing) == {fence[0]}:
            return lines[start + 1:end], end
    raise MarkError(f"{page}:{start + 1}: the block opened here is never closed")


def find_blocks(path: Path, page: str) -> list[Block]:
    """The runnable blocks of the Markdown file `path` (called `page` in messages), in order."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks = []
    i = 0
    while i < len(lines):
        if _fence(lines[i]):
            # A block not marked runnable: what it holds is text (markers in it too).
            i = _fence_body(lines, i, page)[1] + 1
            continue
        if lines[i].strip() != RUN_MARK:
            if lines[i].strip() == OUTPUT_MARK:
                raise MarkError(f"{page}:{i + 1}: {OUTPUT_MARK} without a runnable block above")
            i += 1
            continue
        if i + 1 >= len(lines) or lines[i + 1].strip() != "```python":
            raise MarkError(f"{page}:{i + 1}: {RUN_MARK} must be directly above a ```python block")
        body, end = _fence_body(lines, i + 1, page)
        # Dedented: a block inside a list item is indented with it.
        block = Block(page, i + 3, textwrap.dedent("\n".join(body) + "\n"))
        after = end + 1
        while after < len(lines) and not lines[after].strip():
            after += 1
        if after < len(lines) and lines[after].strip() == OUTPUT_MARK:
            if after + 1 >= len(lines) or lines[after + 1].strip() != "```text":
                raise MarkError(f"{page}:{after + 1}: {OUTPUT_MARK} must be directly above a "
                                "```text block")
            shown, end = _fence_body(lines, after + 1, page)
            block.expected = textwrap.dedent("".join(line + "\n" for line in shown))
            block.expected_line = after + 3
        blocks.append(block)
        i = end + 1
    return blocks


def run_page(blocks: list[dict]) -> list[dict]:
    """Runs one page's blocks in order in one namespace: for each, {"stdout": ...}, or
    {"stdout": ..., "error": traceback} for the block that raised (the page stops there)."""
    namespace: dict = {"__name__": "__main__"}
    results = []
    for block in blocks:
        # Blank lines before the code, so that a traceback's line numbers are the page's.
        code = compile("\n" * (block["line"] - 1) + block["source"], block["page"], "exec")
        printed = io.StringIO()
        try:
            with contextlib.redirect_stdout(printed):
                exec(code, namespace)
        except BaseException:  # noqa: BLE001 - a block's SystemExit is a failure too
            results.append({"stdout": printed.getvalue(), "error": traceback.format_exc()})
            break
        results.append({"stdout": printed.getvalue()})
    return results


def blocks_as_json(blocks: list[Block]) -> str:
    return json.dumps([asdict(b) for b in blocks])


if __name__ == "__main__":
    # The output is written to the real stdout once every block has run: what the blocks print
    # is captured per block, so nothing of theirs can mix with it.
    out = sys.stdout
    json.dump(run_page(json.load(sys.stdin)), out)

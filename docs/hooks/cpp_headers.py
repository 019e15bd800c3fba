"""The C++ API page's generated part: each public header (cpp/include/handsculpt/*.hpp), its
opening comment as text and its declarations, with their `//` comments, as a code block. The
umbrella header comes first; the include lines and the namespace braces are left out."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEADERS = ROOT / "cpp/include/handsculpt"
UMBRELLA = "handsculpt.hpp"
_SKIPPED = ("#pragma once", "#include", "namespace handsculpt {", "}  // namespace handsculpt")


def headers() -> list[Path]:
    """The public headers, the umbrella first."""
    found = sorted(HEADERS.glob("*.hpp"))
    return sorted(found, key=lambda p: p.name != UMBRELLA)


def split(text: str) -> tuple[str, str]:
    """(the opening comment as prose, the declarations)."""
    lines = text.splitlines()
    intro = []
    while lines and lines[0].startswith("//"):
        intro.append(lines.pop(0)[2:].strip())
    body = [line for line in lines if not line.strip().startswith(_SKIPPED)]
    code = "\n".join(body).strip("\n")
    while "\n\n\n" in code:
        code = code.replace("\n\n\n", "\n\n")
    # Brackets in prose (grid[i][j]) would read as Markdown links.
    prose = " ".join(intro).replace("[", "\\[").replace("]", "\\]")
    return prose, code


def render() -> str:
    out = []
    for path in headers():
        intro, code = split(path.read_text(encoding="utf-8"))
        out += [f"## {path.name}", "", intro or f"`handsculpt/{path.name}`", "",
                f'`#include "handsculpt/{path.name}"`', ""]
        if code:
            out += ["```cpp", code, "```", ""]
    return "\n".join(out)

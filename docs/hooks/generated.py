"""MkDocs hook: the pages made from the code at build time (the panel reference from the
add-on's own definitions, the C++ headers), so that they cannot drift from it.

A page asks for a generated part with a marker line of its own, which is replaced whole:
`<!-- generated: panel-reference -->` or `<!-- generated: cpp-headers -->`.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cpp_headers  # noqa: E402
import panel_page  # noqa: E402

MAKERS = {"panel-reference": panel_page.render, "cpp-headers": cpp_headers.render}


def on_page_markdown(markdown, page, config, files):
    lines = []
    for line in markdown.splitlines():
        stripped = line.strip()
        if stripped.startswith("<!-- generated:") and stripped.endswith("-->"):
            name = stripped[len("<!-- generated:"):-len("-->")].strip()
            if name not in MAKERS:
                raise ValueError(f"{page.file.src_path}: no generated part named {name!r} "
                                 f"(known: {', '.join(MAKERS)})")
            lines.append(MAKERS[name]())
        else:
            lines.append(line)
    return "\n".join(lines) + "\n"

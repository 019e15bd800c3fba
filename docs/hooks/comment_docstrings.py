"""Griffe extension: a module constant's `#` comment becomes its docstring in the API reference.

The package documents its constants the house way, with a comment above the assignment or at the
end of its line (`PC2_MAGIC = b"POINTCACHE2\\0"  # ...`); writing each again as a docstring would
say it twice. Only module and class attributes without a docstring are touched, and only when the
comment is on the same line or directly above (no blank line). Loaded by mkdocstrings
(mkdocs.yml) and by tests/python/test_docs_api.py.
"""

from __future__ import annotations

import ast

import griffe


def comment_for(lines: list[str], lineno: int) -> str:
    """The comment documenting the assignment on 1-based line `lineno`: the comment at the end
    of its line, else the block of `#` lines right above it (a heading over a group of trailing
    comments gives way to each one's own); "" if neither."""
    line = lines[lineno - 1]
    if "#" in line:
        # The last "#" outside a string: tokenising the line is overkill for constants.
        code, _, comment = line.rpartition("#")
        if code.count('"') % 2 == 0 and code.count("'") % 2 == 0:
            return comment.strip()
    above = []
    index = lineno - 2
    while index >= 0 and lines[index].lstrip().startswith("#"):
        above.insert(0, lines[index].strip()[1:].strip())
        index -= 1
    return " ".join(above)


class CommentDocstrings(griffe.Extension):
    def on_attribute_instance(self, *, node, attr, agent, **kwargs) -> None:
        if attr.docstring is not None or not isinstance(node, ast.AST):
            return
        if not attr.parent or not (attr.parent.is_module or attr.parent.is_class) or \
                attr.lineno is None:
            return
        try:
            lines = attr.lines_collection[attr.filepath]
        except (KeyError, TypeError):
            return
        text = comment_for(lines, attr.lineno)
        if text and not text.startswith(("noqa", "type:")):
            attr.docstring = griffe.Docstring(text, lineno=attr.lineno, parent=attr)

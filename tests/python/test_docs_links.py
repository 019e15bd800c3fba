"""Every relative link of README.md and the manual (docs/) resolves to a file and, with a #anchor,
to a heading of that file; and every section anchor that files linked to before the README moved
into the manual still resolves where its text lives now. Plain text parsing, no MkDocs build:
the strict build is tested elsewhere, this test says which link broke in a fraction of a second.
"""

import re
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

# A Markdown link or image: [text](target) or [text](target "title"); the text may hold one
# level of brackets (an image inside a link).
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")
EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)   # http:, https:, mailto:, ...

# The anchors of the README's sections and of docs pages that files linked to before the
# README's text moved into the manual (`git grep -n "](#\|\.md#"` on main, and every section
# heading of the old README), each with the place that holds its text now.
FORMER_ANCHORS = {
    "README.md#the-two-commands": "docs/install.md#the-two-commands",
    "README.md#batch-deformation-from-glove-logs":
        "docs/batch.md#batch-deformation-from-glove-logs",
    "README.md#on-a-cluster": "docs/cluster.md#in-short",
    "README.md#importing-recordings-of-other-tools": "docs/importers.md#the-import-command",
    "README.md#sculpting-with-a-webcam": "docs/camera.md#sculpting-with-a-webcam",
    "README.md#live-trackers-a-leap-motion-and-vmc-apps": "docs/live-trackers.md#in-short",
    "README.md#two-hands": "docs/two-hands.md#in-short",
    "README.md#using-the-core-from-python": "docs/method.md#using-the-core-from-python",
    "README.md#hand-input": "docs/sources.md#the-live-sources-in-the-python-package",
    "README.md#what-the-core-computes-and-the-choices-it-makes":
        "docs/method.md#the-choices-section-by-section",
    "README.md#the-papers-earlier-method-and-measuring-deformation-quality":
        "docs/earlier-method.md#the-earlier-method-and-measuring-deformation-quality",
    "README.md#speed": "docs/performance.md#what-the-rows-measure-and-the-caveats",
    "README.md#blender": "docs/install.md#installing-the-add-on-in-blender",
    "README.md#fuzzing-and-mutation-testing": "docs/reliability.md#fuzzing-and-mutation-testing",
    "README.md#layout": "docs/developing.md#layout",
    "docs/importers.md#what-import-writes-and-what-it-refuses-or-warns-about":
        "docs/importers.md#what-import-writes-and-what-it-refuses-or-warns-about",
    "docs/importers.md#joint-recordings-leap-motion-webxr-openxr-mediapipe":
        "docs/importers.md#joint-recordings-leap-motion-webxr-openxr-mediapipe",
    "docs/platforms.md#release-workflow": "docs/platforms.md#release-workflow",
    "docs/angle-map.md#joint-angle-recordings-the-angle-map":
        "docs/angle-map.md#joint-angle-recordings-the-angle-map",
    "docs/batch-checks.md#batch-empty-results-and-mesh-axes":
        "docs/batch-checks.md#batch-empty-results-and-mesh-axes",
    "docs/batch-two-hands.md#batch-two-hands": "docs/batch-two-hands.md#batch-two-hands",
    "docs/cluster.md#on-one-machine-for-tests": "docs/cluster.md#on-one-machine-for-tests",
    "docs/two-hands.md#the-distance-rule": "docs/two-hands.md#the-distance-rule",
    "docs/replay-info.md#how-replay-interpolates": "docs/replay-info.md#how-replay-interpolates",
}


def slug(heading: str) -> str:
    """A heading's anchor as MkDocs (and, for ASCII headings, GitHub) makes it: the text without
    Markdown's marks, lower case, accents and punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)     # a link: its text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "").replace("*", "")
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def prose_lines(text: str):
    """(line number, line) outside fenced code blocks and HTML comments."""
    fenced = False
    text = re.sub(r"<!--.*?-->", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.S)
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line


def anchors(path: Path) -> set[str]:
    """The heading anchors of a Markdown file (a repeated heading also as slug-1, slug_1)."""
    seen: dict[str, int] = {}
    for _, line in prose_lines(path.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if match:
            base = slug(match.group(2))
            seen[base] = seen.get(base, -1) + 1
            if seen[base]:
                seen[f"{base}-{seen[base]}"] = 0
                seen[f"{base}_{seen[base]}"] = 0
    return set(seen)


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


def links(path: Path):
    """(line number, target) of every relative link in a Markdown file."""
    for number, line in prose_lines(path.read_text(encoding="utf-8")):
        line = re.sub(r"``[^`]*``|`[^`]*`", "", line)                 # inline code: no links
        for match in LINK.finditer(line):
            target = match.group(1)
            if not EXTERNAL.match(target) and not target.startswith("/"):
                yield number, target


def problem(source: Path, target: str) -> str | None:
    """Why target, linked from source, does not resolve (None when it does)."""
    path_part, _, anchor = target.partition("#")
    file = (source.parent / path_part).resolve() if path_part else source
    if not file.exists():
        return f"no file {path_part}"
    if anchor and file.suffix == ".md" and anchor not in anchors(file):
        return f"no heading #{anchor} in {shown(file)}"
    if anchor and file.suffix != ".md":
        return f"an anchor into {file.name}, which has no headings"
    return None


def shown(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def broken_links(files) -> list[str]:
    return [f"{shown(path)}:{number}: {target}: {why}"
            for path in files for number, target in links(path)
            if (why := problem(path, target))]


def test_every_relative_link_and_anchor_resolves():
    assert broken_links(pages()) == []


@pytest.mark.parametrize("former", sorted(FORMER_ANCHORS))
def test_a_former_anchor_resolves_where_its_text_lives_now(former):
    assert problem(ROOT / "README.md", FORMER_ANCHORS[former]) is None


def test_the_checks_fail_on_broken_links(tmp_path):
    (tmp_path / "other.md").write_text("# Other page\n\n## A section, with `code`\n")
    page = tmp_path / "page.md"
    page.write_text("# Page\n\n[ok](other.md#a-section-with-code) [self](#page)\n"
                    "[gone](missing.md) [no anchor](other.md#no-such) ![pic](nope.png)\n"
                    "[self gone](#nowhere) [web](https://example.org/x#y)\n"
                    "```\n[in code](ignored.md)\n```\n")
    found = broken_links([page])
    assert [line.split(": ", 1)[1].split(":")[0] for line in found] == [
        "missing.md", "other.md#no-such", "nope.png", "#nowhere"]
    assert problem(page, "other.md#a-section").startswith("no heading #a-section in ")


def test_slugs_are_the_sites():
    assert slug("What `import` writes, and what it refuses or warns about") == \
        "what-import-writes-and-what-it-refuses-or-warns-about"
    assert slug("Live trackers: a Leap Motion, and VMC apps") == \
        "live-trackers-a-leap-motion-and-vmc-apps"
    assert slug("The paper's earlier method, and measuring deformation quality") == \
        "the-papers-earlier-method-and-measuring-deformation-quality"
    assert slug("Two hands in batch: `--pair`") == "two-hands-in-batch-pair"

"""The C++ bindings' docstrings (cpp/bindings/*.cpp) agree with the comments of the public
headers (cpp/include/handsculpt/*.hpp) that they bind: both are written by hand, so a test holds
them together (STYLE.md, "Generated, not repeated").

A docstring speaks Python (shapes, dtypes, keyword names) and a header comment C++ (pointers,
counts), so they are not compared word for word. What both must say alike is what the C++ side
defines, and a docstring may only repeat it:
  - the paper's symbols (P_c, d_h, S_u, N0, ...): each symbol a docstring uses is in the comments
    of a header it binds, unless the docstring names an argument by it (`distance` (d_c));
  - the paper's sections and equations (§4, equation 7): each is cited in such a header too;
  - the choices of a C++ enum ('distance', 'border', 'sum' for BlendRule): a docstring that lists
    two or more of an enum's values lists them all, and no other.
"A header it binds" is one that declares a function the binding calls or names, or the class
its method belongs to. Only the sources are read: nothing is built.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINDINGS = ROOT / "cpp" / "bindings"
HEADERS = ROOT / "cpp" / "include" / "handsculpt"

# A paper symbol: a letter with a one-character subscript (P_c, u_3, w_h), or a capital and a digit
# (N0); longer names with underscores are Python's (palm_sign, to_arrays).
SYMBOL = re.compile(r"(?<![\w.])([A-Za-z]_[A-Za-z0-9]|[A-Z][0-9])(?![\w(])")
CITATION = re.compile(r"§\s*(\d+(?:\.\d+)*)|equation \(?(\d+)\)?", re.IGNORECASE)
# `arg` (d_c): the docstring itself names an argument by a symbol.
ALIAS = re.compile(r"`\w+` \(([A-Za-z]_[A-Za-z0-9])\)")
CHOICE = re.compile(r"'(\w+)'")
# The calls that register a binding (a class's docstring is its py::class_'s last argument).
REGISTRATION = re.compile(
    r"(m\.def|\.def_static|\.def_property_readonly|\.def|py::class_<[^>]*>)\(")


@dataclasses.dataclass
class Bound:
    """One binding: where it is, its Python name, its docstring, and the C++ names it uses."""

    file: str
    name: str
    doc: str
    names: set[str]

    def __str__(self) -> str:
        return f"{self.file}: {self.name}"


def without_comments(code: str) -> str:
    """code without its // and /* */ comments (string and character literals kept)."""
    out, i, quote = [], 0, None
    while i < len(code):
        c = code[i]
        if quote:
            out.append(c)
            if c == "\\":
                out.append(code[i + 1])
                i += 1
            elif c == quote:
                quote = None
        elif c in "\"'":
            quote = c
            out.append(c)
        elif code.startswith("//", i):
            i = code.find("\n", i) - 1 if "\n" in code[i:] else len(code)
        elif code.startswith("/*", i):
            i = code.index("*/", i) + 1
        else:
            out.append(c)
        i += 1
    return "".join(out)


def call_arguments(code: str, start: int) -> str:
    """The text between the parenthesis before `start` and the one that closes it."""
    depth, i, quote = 1, start, None
    while depth:
        c = code[i]
        if quote:
            if c == "\\":
                i += 1
            elif c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
        i += 1
    return code[start:i - 1]


def string_literals(text: str) -> list[str]:
    return [m.group(1).replace('\\"', '"') for m in re.finditer(r'"((?:[^"\\]|\\.)*)"', text)]


def read_bindings(path: Path) -> list[Bound]:
    """Every binding of one file: m.def, .def, .def_static, .def_property_readonly, py::class_."""
    code = without_comments(path.read_text(encoding="utf-8"))
    found, owner = [], set()
    for match in REGISTRATION.finditer(code):
        args = call_arguments(code, match.end())
        if match.group(1).startswith("py::class_"):
            owner = set(re.findall(r"\b[A-Z]\w*", match.group(1)[len("py::class_"):]))
        elif match.group(1) == "m.def":         # a module function: no class's method
            owner = set()
        named = re.match(r'\s*(?:m\s*,\s*)?"([^"]+)"', args)
        name = named.group(1) if named else "__init__"
        # The docstring: the string literals that end the argument list, after the name.
        tail = re.search(r'((?:\s*"(?:[^"\\]|\\.)*")+)\s*$', args)
        doc = ""
        if tail and (not named or tail.start() > named.end()):
            doc = "".join(string_literals(tail.group(1)))
        code_only = re.sub(r'"(?:[^"\\]|\\.)*"', '""', args)
        # The types and free functions it names; not methods (`s.Refit(`): a method is its
        # class's, whose header the class's name brings.
        uses = set(re.findall(r"(?<![.>\w])([A-Z]\w*)", code_only))
        found.append(Bound(path.name, name, doc, uses | owner))
    return found


def all_bindings() -> list[Bound]:
    return [b for path in sorted(BINDINGS.glob("*.cpp")) for b in read_bindings(path)]


@dataclasses.dataclass
class Header:
    """One public header: the names it declares, its comments as one text, its enums."""

    declares: set[str]
    comments: str
    enums: dict[str, list[str]]


def read_header(path: Path) -> Header:
    text = path.read_text(encoding="utf-8")
    comments = " ".join(part.split("//", 1)[1].strip() for part in text.splitlines()
                        if "//" in part)
    code = without_comments(text)
    declares = set(re.findall(r"\b([A-Z]\w*)\s*\(", code))
    declares |= set(re.findall(r"\b(?:class|struct|enum class)\s+([A-Z]\w*)", code))
    enums = {name: re.findall(r"\bk([A-Z]\w*)", body)
             for name, body in re.findall(r"enum class (\w+)\s*\{([^}]*)\}", code)}
    return Header(declares, comments, enums)


def all_headers() -> dict[str, Header]:
    return {path.name: read_header(path) for path in sorted(HEADERS.glob("*.hpp"))}


def snake(constant: str) -> str:
    """An enum constant's name as Python spells the choice: kDistance -> 'distance'."""
    return re.sub(r"(?<!^)([A-Z])", r"_\1", constant).lower()


def disagreements(doc: str, headers: list[Header]) -> list[str]:
    """What `doc` says of the C++ side that the comments of `headers` do not say."""
    said = " ".join(h.comments for h in headers)
    problems = []
    own = set(ALIAS.findall(doc))
    for symbol in sorted(set(SYMBOL.findall(doc)) - own):
        if not re.search(r"(?<![\w.])" + re.escape(symbol) + r"(?!\w)", said):
            problems.append(f"the symbol {symbol} is in no comment of its headers")
    cited = {a or b for a, b in CITATION.findall(said)}
    for section, equation in CITATION.findall(doc):
        if (section or equation) not in cited:
            what = f"§{section}" if section else f"equation {equation}"
            problems.append(f"{what} is cited by no comment of its headers")
    quoted = set(CHOICE.findall(doc))
    for header in headers:
        for enum, constants in header.enums.items():
            choices = {snake(c) for c in constants}
            if len(quoted & choices) >= 2 and quoted & choices != choices:
                problems.append(f"{enum}'s choices are {sorted(choices)}, the docstring quotes "
                                f"{sorted(quoted & choices)}")
    return problems


def headers_of(bound: Bound, headers: dict[str, Header]) -> list[Header]:
    return [h for h in headers.values() if bound.names & h.declares]


BOUND = [b for b in all_bindings() if b.doc]
HEADER_FILES = all_headers()


def test_the_bindings_and_headers_are_read():
    """The readers find what is there (so that the checks below cannot pass on nothing)."""
    names = {b.name for b in BOUND}
    assert len(BOUND) >= 50, len(BOUND)
    assert {"bind", "deform", "blend_weights", "combine_offsets", "extend_grid", "HandSurface",
            "refit_hand", "from_palm", "deform_earlier", "set_num_threads"} <= names
    assert HEADER_FILES["blend.hpp"].enums["BlendRule"] == ["Distance", "Border", "Sum"]
    assert "BlendWeights" in HEADER_FILES["blend.hpp"].declares
    blend = next(b for b in BOUND if b.name == "blend_weights")
    assert {"BlendWeights", "AsRule"} <= blend.names and "w_h" in SYMBOL.findall(blend.doc)


def test_each_documented_binding_binds_a_header():
    assert [str(b) for b in BOUND if not headers_of(b, HEADER_FILES)] == []


@pytest.mark.parametrize("bound", BOUND, ids=str)
def test_a_docstring_says_what_its_headers_say(bound):
    assert disagreements(bound.doc, headers_of(bound, HEADER_FILES)) == []


# --- the check itself, on docstrings and headers that disagree ------------------------------

BLEND = HEADER_FILES["blend.hpp"]


def test_a_symbol_the_header_renamed_is_found():
    doc = next(b for b in BOUND if b.name == "blend_weights").doc
    assert disagreements(doc, [BLEND]) == []
    renamed = dataclasses.replace(BLEND, comments=BLEND.comments.replace("w_h", "omega_h"))
    assert disagreements(doc, [renamed]) == ["the symbol w_h is in no comment of its headers"]
    assert disagreements("Moves P_c.", [BLEND]) == [
        "the symbol P_c is in no comment of its headers"]
    # Named by the docstring for an argument: no claim about the C++ side.
    assert disagreements("P_c at `distance` (d_c) from the palm.", [BLEND]) == [
        "the symbol P_c is in no comment of its headers"]


def test_a_citation_the_header_lacks_is_found():
    surface = HEADER_FILES["surface.hpp"]
    assert disagreements("The hand surface (paper §3.2).", [surface]) == []
    assert disagreements("The hand surface (paper §3.3).", [surface]) == [
        "§3.3 is cited by no comment of its headers"]
    assert disagreements("Equation (7) with weights.", [surface]) == [
        "equation 7 is cited by no comment of its headers"]


def test_choices_that_leave_out_an_enum_value_are_found():
    assert disagreements("rule: 'distance', 'border' or 'sum'.", [BLEND]) == []
    assert disagreements("rule: 'distance' or 'border'.", [BLEND]) == [
        "BlendRule's choices are ['border', 'distance', 'sum'], the docstring quotes "
        "['border', 'distance']"]
    # One value quoted is a mention, not a list of the choices.
    assert disagreements("rule 'distance' (the default).", [BLEND]) == []


def test_comments_are_left_out_and_docstrings_read_whole(tmp_path):
    code = ('m.def("f", [](int a) { return Call(a); /* Other( */ }, // Else(\n'
            '      py::arg("a"), "First " "second \\"quoted\\" (paren.");\n')
    assert "Other" not in without_comments(code) and "Else" not in without_comments(code)
    path = tmp_path / "bind_sample.cpp"
    path.write_text(code, encoding="utf-8")
    assert [(b.name, b.doc, b.names) for b in read_bindings(path)] == [
        ("f", 'First second "quoted" (paren.', {"Call"})]

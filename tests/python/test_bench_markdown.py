"""scripts/bench.py --markdown: the table the manual includes (docs/performance-table.md), headed
by the machine and the date, written whole or not at all."""

import datetime
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import bench  # noqa: E402

ROWS = [("fit (9x9 control points, C++)", "—", "5.00 ms–10.00 ms", "≤ 5 µs", "1.72 µs", "—", ""),
        ("deform, 10,012 vertices", "10,012", "500.60 ms", "", "80.48 µs", "8 ns", "6,220x")]
WHEN = datetime.datetime(2026, 12, 25, 9, 30, tzinfo=datetime.timezone.utc)


def test_the_page_names_the_machine_and_the_date_above_the_table(tmp_path):
    page = tmp_path / "performance-table.md"
    bench.write_markdown(page, bench.markdown_table(ROWS), when=WHEN)
    text = page.read_text(encoding="utf-8")
    head, table = text.split("\n\n", 1)
    assert "2026-12-25" in head and "CPUs" in head and "kernel threads" in head
    assert "kernels " in head
    lines = table.splitlines()
    assert lines[0].startswith("| stage | vertices |") and lines[1] == "|---" * 7 + "|"
    assert lines[2:] == ["| " + " | ".join(row) + " |" for row in ROWS]


def test_a_failed_write_leaves_the_old_page_and_no_temporary(tmp_path):
    page = tmp_path / "performance-table.md"
    page.write_text("the old table\n", encoding="utf-8")
    with pytest.raises(TypeError):
        bench.write_markdown(page, None, when=WHEN)     # fails after the temporary is open
    assert page.read_text(encoding="utf-8") == "the old table\n"
    assert [p.name for p in tmp_path.iterdir()] == ["performance-table.md"]

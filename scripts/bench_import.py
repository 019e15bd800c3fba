"""HandSculpt import (`handsculpt import`, handsculpt.importing) on real recordings: the largest
shared Leap Motion file, a WebXR pose file, and a glove study's angle CSV of 100k rows, each
read, converted and written as HSLOG the way the command does it; then `handsculpt info` and
the bone-keeping replay of the imported Leap log. rows() returns the rows for scripts/bench.py's
table.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from handsculpt import importing, loginfo
from handsculpt.hand import SENSOR_NAMES
from handsculpt.logs import Replay, read_log, write_log

ROOT = Path(__file__).resolve().parent.parent
RECORDINGS = ROOT / "tests" / "data" / "recordings"
STUDY_ROWS = 100_000


def _best(fn, repeats: int) -> tuple[float, object]:
    best, value = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - start)
    return best, value


def _study(tmp: Path) -> tuple[Path, Path]:
    """A CyberGlove study's export: 23 columns in radians, flexion negative, 100 Hz, four trials
    whose clocks restart."""
    rng = np.random.default_rng(7)
    names = ["TRot", "TMCP", "TIJ", "TAbd", "IMCP", "IPIJ", "IDIJ", "MMCP", "MPIJ", "MDIJ",
             "MIAbd", "RMCP", "RPIJ", "RDIJ", "RMAbd", "PMCP", "PPIJ", "PDIJ", "PRAbd", "Arch",
             "WPitch", "WYaw"]
    t = np.tile(np.arange(STUDY_ROWS // 4) / 100.0, 4)
    values = np.radians(rng.uniform(0.0, 10.0, (STUDY_ROWS, len(names))))   # in every range
    csv = tmp / "study.csv"
    with csv.open("w") as f:
        f.write("t," + ",".join(names) + "\n")
        np.savetxt(f, np.column_stack([t, -values]), delimiter=",", fmt="%.9g")
    angle_map = tmp / "study-map.json"
    angle_map.write_text(json.dumps({"time": "t", "units": "rad", "sensors": {
        name: "-" + column for name, column in zip(SENSOR_NAMES, names)}}))
    return csv, angle_map


def rows(fmt=str, repeats: int = 3) -> list[tuple[str, ...]]:
    out_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        csv, angle_map = _study(tmp)
        cases = [
            ("leap", RECORDINGS / "leap-playback" / "grab.json.lz", {}),
            ("webxr", RECORDINGS / "webxr-poses" / "poses-right.json", {}),
            ("angles", csv, {"map": angle_map}),
        ]
        for fmt_name, path, options in cases:
            def run():
                imported = importing.import_file(fmt_name, path, **options)
                for item in imported:
                    write_log(item.log, tmp / item.name, overwrite=True)
                return imported
            wall, imported = _best(run, repeats)
            samples = sum(len(item.log) for item in imported)
            size = path.stat().st_size
            out_rows.append((
                f"import {fmt_name}: {path.name} ({size / 1e6:.2f} MB) → {len(imported)} "
                f"log(s), .hslog.gz", f"{samples:,} samples", "", "", fmt(wall),
                f"{fmt(wall / samples)} / sample", ""))
        leap_log = tmp / "grab.hslog.gz"
        wall, _ = _best(lambda: loginfo.describe(read_log(leap_log)), repeats)
        out_rows.append(("info: grab.hslog.gz (read, rates, ranges, finger lengths)", "", "", "",
                         fmt(wall), "", ""))
        replay = Replay(leap_log)
        count = int(replay.duration * 120.0)
        times = replay.start + np.arange(count) / 120.0
        wall, _ = _best(lambda: replay.grids_at(times), repeats)
        out_rows.append((f"replay: {count} Leap frames at 120 Hz, bone lengths kept", "", "", "",
                         fmt(wall), f"{fmt(wall / count)} / frame", ""))
    return out_rows


if __name__ == "__main__":
    for row in rows():
        print(" | ".join(row))

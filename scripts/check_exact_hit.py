"""The exact hit against the independent reference (tests/python/reference_hit.py) on many
hand/projection cases: prints one row per case and the totals the README quotes.

    .venv/bin/python scripts/check_exact_hit.py [--vertices N] [--seeds K]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tests" / "python"))

from reference_hit import HANDS, Case, compare  # noqa: E402

MODES = ("front", "behind", "parallel", "grazing", "near")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=3000)
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    print("| case | paper-mapped | lost | reference hits | compared | other point | fallback | "
          "rest error / size |")
    print("|---|---|---|---|---|---|---|---|")
    totals = {}
    start = time.perf_counter()
    for seed in range(args.seeds):
        for hand in HANDS:
            for mode in MODES:
                o = compare(Case(f"{hand}-{mode}-{seed}", hand, mode, seed), args.vertices)
                print(f"| {hand} {mode} #{seed} | {o.paper_mapped} | {o.lost} | "
                      f"{o.reference_hits} | {o.compared} | {o.disagree} | {o.fallback} | "
                      f"{o.rest_error:.1e} |")
                t = totals.setdefault(hand, [0, 0, 0, 0, 0.0])
                t[0] += o.lost
                t[1] += o.compared
                t[2] += o.disagree
                t[3] += o.fallback
                t[4] = max(t[4], o.rest_error)
    cases = args.seeds * len(HANDS) * len(MODES)
    print(f"\n{cases} cases, {args.vertices} vertices each, "
          f"{time.perf_counter() - start:.0f} s")
    print("| hand | lost | first-hit agreement | fallback | worst rest error / size |")
    print("|---|---|---|---|---|")
    for hand, (lost, compared, disagree, fallback, rest) in totals.items():
        print(f"| {hand} | {lost} | {1 - disagree / compared:.4%} ({disagree} of {compared:,}) | "
              f"{fallback} | {rest:.1e} |")


if __name__ == "__main__":
    main()

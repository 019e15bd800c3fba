"""The handsculpt command: `handsculpt SUBCOMMAND ...` (also `python -m handsculpt ...`).

Subcommands:
    batch   deform a mesh from recorded glove logs into point caches (handsculpt.batch)
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="handsculpt", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    sub.required = True
    from . import batch

    batch_parser = sub.add_parser("batch", help="deform a mesh from glove logs into point caches",
                                  description=batch.__doc__.split("\n")[0])
    batch.add_arguments(batch_parser)
    batch_parser.set_defaults(run=batch.run_from_args)
    args = parser.parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

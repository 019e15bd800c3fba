"""Runs one Python fuzz target of fuzz/targets.py under atheris (coverage-guided, libFuzzer inside).

    HANDSCULPT_FUZZ_TARGET=NAME .venv/bin/python fuzz/atheris_run.py [libFuzzer flags] CORPUS_DIR...

The flags are libFuzzer's (-max_total_time=S, -runs=N, -seed=N, -merge=1, -artifact_prefix=P, ...);
-max_len defaults to the target's cap. The target is named by the environment, not the command
line, because libFuzzer runs the same command line again for -merge=1. handsculpt and python-osc
are instrumented for coverage, numpy is not. An exception that escapes the target is a crash:
atheris prints its traceback and writes the input to the artifact prefix.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

with atheris.instrument_imports(include=["handsculpt", "pythonosc", "fuzz"]):
    from fuzz.targets import TARGETS


def main(argv: list[str]) -> None:
    # python-osc logs every element it cannot identify; the targets check what reaches the caller.
    logging.disable(logging.WARNING)
    name = os.environ.get("HANDSCULPT_FUZZ_TARGET")
    if name not in TARGETS:
        sys.exit(f"{argv[0]}: set HANDSCULPT_FUZZ_TARGET to one of {', '.join(TARGETS)}")
    target = TARGETS[name]
    # libFuzzer runs argv[0] again for -merge=1: scripts/fuzz's wrapper names itself here.
    argv = [os.environ.get("HANDSCULPT_FUZZ_ARGV0", argv[0])] + argv[1:]
    if not any(arg.startswith("-max_len=") for arg in argv):
        argv = argv + [f"-max_len={target.max_len}"]
    atheris.Setup(argv, target.run)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)

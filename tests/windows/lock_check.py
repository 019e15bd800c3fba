"""The batch output lock (handsculpt.batch.OutputLock) between processes, for
tests/python/test_windows.py, which runs it under wine with the Windows CPython:

    python lock_check.py hold FOLDER   takes the lock, prints "held PID", and holds it until a
                                       line comes on stdin; then releases it, prints "released"
    python lock_check.py try FOLDER    tries once: prints "refused: MESSAGE" (exit 3) or
                                       "acquired" (then releases it; exit 0)
"""

from __future__ import annotations

import os
import sys

from handsculpt.batch import BatchError, OutputLock


def main(mode: str, folder: str) -> int:
    if mode == "hold":
        with OutputLock(folder):
            print(f"held {os.getpid()}", flush=True)
            sys.stdin.readline()
        print("released", flush=True)
        return 0
    if mode == "try":
        try:
            OutputLock(folder).acquire().release()
        except BatchError as exc:
            print(f"refused: {exc}", flush=True)
            return 3
        print("acquired", flush=True)
        return 0
    raise SystemExit(f"lock_check.py: mode must be hold or try, not {mode!r}")


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))

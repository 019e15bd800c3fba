"""The handsculpt command: `handsculpt SUBCOMMAND ...` (also `python -m handsculpt ...`).

Subcommands:
    batch   deform a mesh from recorded glove logs into point caches (handsculpt.batch)
    import  turn recordings of other tools into HandSculpt logs (handsculpt.importing)
    camera  the camera tracker: a webcam or a video -> the hand over OSC and/or a joints log
            (handsculpt.camera.cli; needs the camera part: OpenCV and MediaPipe)
    emulate a device speaking its real protocol, for trying without hardware
            (handsculpt.emulate: cyberglove, fastrak, flock, leap, vmc)
    record  a live source (the simulated glove, a glove, OSC, a Leap, VMC) -> a log, without
            Blender (handsculpt.record)
    info    what a log holds: duration, rate, takes, handedness, ranges, hand size (handsculpt.loginfo)
    worker  Dask worker processes for `batch --scheduler` on a cluster, after checking this
            machine's handsculpt, core, bpy and Python (handsculpt.batch.worker; needs the
            cluster extra: distributed)
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="handsculpt", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    sub.required = True
    from . import batch, importing, loginfo, record
    from .batch import worker             # imports distributed only when it runs
    from .camera import cli as camera     # imports OpenCV and MediaPipe only when it runs

    for name, module, help_ in (
            ("batch", batch, "deform a mesh from glove logs into point caches"),
            ("camera", camera, "track a hand with a webcam (or a video file)"),
            ("import", importing, "turn recordings of other tools into HandSculpt logs"),
            ("info", loginfo, "what a log holds"),
            ("record", record, "record a live source into a log"),
            ("worker", worker, "run Dask workers for batch on a cluster")):
        command = sub.add_parser(name, help=help_, description=module.__doc__.split("\n")[0])
        module.add_arguments(command)
        command.set_defaults(run=module.run_from_args)
    # The device emulators keep their own command line (handsculpt.emulate), passed on as it is.
    emulate = sub.add_parser("emulate", help="emulate a device (a CyberGlove, a FASTRAK, a Flock "
                             "of Birds, a Leap service, a VMC sender) for trying without hardware",
                             add_help=False)
    emulate.add_argument("args", nargs=argparse.REMAINDER)
    emulate.set_defaults(run=_emulate)
    args = parser.parse_args(argv)
    return int(args.run(args) or 0)


def _emulate(args: argparse.Namespace) -> int:
    from . import emulate

    return emulate.main(args.args)


if __name__ == "__main__":
    sys.exit(main())

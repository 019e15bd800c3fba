"""Writes the hand-made seed files of every fuzz corpus into tests/fuzz/<target>/seed-*.

    .venv/bin/python fuzz/seeds.py [CORPUS_ROOT]

Seeds are small valid inputs of each kind (and a few damaged ones the readers handle), so that
the fuzzers start from deep inside the formats. The output is deterministic: running this again
rewrites the same bytes. Files that the fuzzers kept, and findings, sit beside the seeds under
other names and are left alone.
"""

from __future__ import annotations

import gzip
import struct
import sys
from pathlib import Path

from pythonosc import osc_message_builder

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from fuzz.import_seeds import IMPORT_SEEDS

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "tests" / "fuzz"


def _glove_log() -> bytes:
    header = ('#handsculpt-log {"format":"HSLOG","version":1,"kind":"glove","device":"seed",'
              '"sensors":3,"units":"cm","rate_hz":100.0,"clock":"monotonic",'
              '"created":"2025-01-01T00:00:00Z","calibration":{},"hand_model":{}}\n')
    return (header + "0.0 0a80ff\n# a comment\n\n0.01 0b81fe 1.5 -2.0 3.25 1.0 0.0 0.0 0.0\n"
            "0.02 0c82fd 1.5 -2.0 3.25 0.7071 0.7071 0.0 0.0\n").encode()


def _joints_log() -> bytes:
    header = ('#handsculpt-log {"format":"HSLOG","version":1,"kind":"joints","joints":2,'
              '"layout":null,"units":"mm","rate_hz":null}\n')
    return (header + "1.0 0 0 0 10 20 30\n1.5 1 2 3 11 21 31 0 0 0 0 0 0 1\n").encode()


def _v2_log(kind: str, keys: str, lines: str) -> bytes:
    header = (f'#handsculpt-log {{"format":"HSLOG","version":2,"kind":"{kind}","device":"seed",'
              f'{keys},"units":"cm","rate_hz":null,"clock":"recording",'
              '"created":"2025-01-01T00:00:00Z","calibration":{},"hand_model":{}}\n')
    return (header + lines).encode()


def _angles_log() -> bytes:
    angles = " ".join(f"{1.5 * k:g}" for k in range(22))
    return _v2_log("angles", '"sensors":22,"sensors_given":["index_mcp","wrist_yaw"]',
                   f"0.0 {angles}\n0.01 {angles} 1 2 3 1 0 0 0\n")


def _tracker_log() -> bytes:
    return _v2_log("tracker", '"station":2', "0.0 1 2 3 1 0 0 0\n0.02 1.5 2 3 0.7071 0.7071 0 0\n")


def _two_hand_log() -> bytes:
    """A version 3 log of both hands: per-hand fields, the hands' lines interleaved."""
    header = ('#handsculpt-log {"format":"HSLOG","version":3,"kind":"glove","hands":["left",'
              '"right"],"device":"seed","sensors":3,"units":"cm","rate_hz":100.0,"clock":'
              '"monotonic","created":"2025-01-01T00:00:00Z","calibration":{},"hand_model":{},'
              '"hand_headers":{"left":{"hand_model":{"handedness":"left"}},"right":{"station":'
              '2}}}\n')
    return (header + "left 0.0 0a80ff\nright 0.0 0b81fe 1.5 -2.0 3.25 1.0 0.0 0.0 0.0\n"
            "# a comment\nright 0.01 0c82fd\nleft 0.005 0d83fc 0 0 0 0.7071 0.7071 0.0 0.0\n"
            ).encode()


def _log_seeds() -> dict[str, bytes]:
    glove = _glove_log()
    return {
        "seed-two-hands-v3.hslog": _two_hand_log(),
        "seed-glove.hslog": glove,
        "seed-joints.hslog": _joints_log(),
        "seed-crlf-bom.hslog": b"\xef\xbb\xbf" + glove.replace(b"\n", b"\r\n"),
        "seed-cut-off.hslog": glove[:-7],
        "seed-angles-v2.hslog": _angles_log(),
        "seed-tracker-v2.hslog": _tracker_log(),
    }


def _gzip(data: bytes) -> bytes:
    """gzip with a fixed header: mtime 0 and the OS byte 3 (Unix), which CPython 3.11 writes and
    3.13 does not (it writes 255), so the seeds are the same bytes from either."""
    out = bytearray(gzip.compress(data, mtime=0))
    out[9] = 3
    return bytes(out)


def _log_gz_seeds() -> dict[str, bytes]:
    glove, joints = _glove_log(), _joints_log()
    whole = _gzip(glove)
    return {
        "seed-glove.hslog.gz": whole,
        "seed-two-members.hslog.gz": _gzip(glove[:120]) + _gzip(glove[120:]),
        "seed-no-trailer.hslog.gz": whole[:-8],
        "seed-joints-text.hslog": joints,  # compressed by the target
        "seed-two-hands-v3.hslog.gz": _gzip(_two_hand_log()),
    }


def _csv_seeds() -> dict[str, bytes]:
    return {
        "seed-names.csv": b"t,s0,s1,s2,qw,qx,qy,qz,x,y,z\n# comment\n0.0,10,20,30,1,0,0,0,1,2,3\n"
                          b"0.01,11,21,31,,,,,,,\n0.02,300,-5,30.4,0,1,0,0,1.5,2.5,3.5\n",
        "seed-indices.csv": b"0,100,200\n10,101,201\n20,102,202\n",
        "seed-semicolon.csv": b"time;a;b;x;y;z;w\n0;1;2;0;0;0;1\n1;3;4;0.5;0.5;0.5;0.5\n",
        "seed-tabs.csv": b"0\t12\t1\t2\t3\n0.5\t13\t4\t5\t6\n",
    }


def _osc_message(address: str, *values) -> bytes:
    builder = osc_message_builder.OscMessageBuilder(address=address)
    for value in values:
        builder.add_arg(value)
    return builder.build().dgram


def _osc_seeds() -> dict[str, bytes]:
    grid = [float(k % 7) * 3.5 for k in range(75)]
    joints = _osc_message("/handsculpt/joints", "grid5x5", *grid)
    wrist = _osc_message("/handsculpt/wrist", 1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 0.5)
    # OSC 1.0 bundle: the tag, the time tag 1 ("immediately"), then size-prefixed elements.
    bundle = b"#bundle\x00" + struct.pack(">Q", 1) + b"".join(
        struct.pack(">i", len(dgram)) + dgram for dgram in (joints, wrist))
    return {
        "seed-joints-layout-arg.osc": joints,
        "seed-mediapipe-address.osc": _osc_message("/handsculpt/joints/mediapipe21",
                                                   *[float(k) for k in range(63)]),
        "seed-wrist-ints.osc": _osc_message("/handsculpt/wrist", 1, 2, 3, 1, 0, 0, 0),
        "seed-bundle.osc": bundle,
    }


def _cyberglove_seeds() -> dict[str, bytes]:
    values18 = bytes(range(10, 28))
    values22 = bytes(range(40, 62))
    stamp = bytes([0x80 | 0x02, 0x10, 0x01, 0x20, 0x30])  # tick byte 1 is really 0
    return {
        "seed-stream-18.bin": (b"S" + values18 + b"\x00") * 3,
        "seed-stream-22-stamp-status.bin": b"S" + values22 + stamp + b"\x81\x00"
                                           + b"S" + values22 + stamp + b"\x80\x00",
        "seed-poll-22-status.bin": b"G" + values22 + b"\x83\x00" + b"G" + values22 + b"\x81es\x00",
        "seed-errors-junk.bin": b"eg\x00\x07\x08S" + values18 + b"\x00" + b"S" + values18[:5]
                                + b"\x00e?\x00",
    }


def _fastrak_ascii(station: int, fields: list[float], decimals: list[int]) -> bytes:
    text = "".join(f"{v:7.{d}f}" for v, d in zip(fields, decimals))
    return f"0{station} {text}\r\n".encode()


def _fastrak_seeds() -> dict[str, bytes]:
    pos_quat = _fastrak_ascii(1, [-24.74, 14.23, 16.78, 0.5225, -0.7601, -0.2656, 0.2805],
                              [2, 2, 2, 4, 4, 4, 4])
    euler = (b"03 " + "".join(f"{v:7.2f}" for v in (1.5, -2.25, 30.0)).encode() + b" "
             + "".join(f"{v:7.2f}" for v in (90.0, -45.0, 179.99)).encode() + b"\r\n")
    binary = b"01 " + struct.pack("<3f", -24.74, 14.23, 16.78) + struct.pack(
        "<4f", 0.5225, -0.7601, -0.2656, 0.2805) + b"\r\n"
    binary_euler = (b"03  " + struct.pack("<3f", 1.0, 2.0, 3.0) + struct.pack("<3f", 10, 20, 30)
                    + struct.pack("<4f", 1, 0, 0, 0) + b"\r\n")
    return {
        "seed-ascii.bin": pos_quat + _fastrak_ascii(3, [1, 2, 3, 1, 0, 0, 0],
                                                    [2, 2, 2, 4, 4, 4, 4]),
        "seed-ascii-euler.bin": euler + b"2 1 status text\r\n",
        "seed-binary.bin": binary * 2 + b"2 E*ERROR* code -12\r\n",
        "seed-binary-euler.bin": binary_euler,
    }


def _flock_word(value: int, first: bool) -> bytes:
    word = value & 0xFFFF
    ls = (word >> 2) & 0x7F
    ms = (word >> 9) & 0x7F
    return bytes([ls | (0x80 if first else 0), ms])


def _flock_record(values: list[int]) -> bytes:
    return b"".join(_flock_word(v, k == 0) for k, v in enumerate(values))


def _flock_seeds() -> dict[str, bytes]:
    return {
        "seed-position-angles.bin": _flock_record([1000, -2000, 3000, 4000, -5000, 6000]) * 2,
        "seed-position.bin": _flock_record([100, 200, -300]),
        "seed-quaternion.bin": _flock_record([32767, 0, 0, 0]) + _flock_record([16384] * 4),
        "seed-junk.bin": b"\x01\x02" + _flock_record([1, 2, 3, 4, 5, 6])[:7]
                         + _flock_record([7, 8, 9]),
    }


# The C++ targets read their input as a sequence of choices (cpp/fuzz/fuzz_input.hpp): a 0 byte
# keeps the sane value, so these seeds are mostly zeros with a few choices set.


def _near(step: int, power: int = 8) -> bytes:
    """A Near() perturbation: tag 128 + power (2^(power - 8) times the scale), then step/128."""
    return bytes([128 + power, step & 0xFF])


def _bind_deform_seed(*, params: int, mode: int, count: int, refine: bool, ramp: int,
                      vertex: bytes = bytes(4), pose: bytes = b"") -> bytes:
    grid = bytes(75) + bytes(1)                    # 5x5 hand kept, border kept
    chosen = bytes([params, params])               # u and v parameters: uniform, chord, perturbed
    if params == 2:
        chosen = bytes([2]) + bytes(7) + bytes([2]) + bytes(7)
    projection = bytes(3) + bytes([mode, 0])       # no side shift, mode, distance kept
    vertices = bytes([count]) + vertex * count
    options = bytes([0 if refine else 255, ramp])
    return grid + chosen + projection + vertices + options + pose


def _core_bind_deform_seeds() -> dict[str, bytes]:
    curl = _near(40, 9) * 3 + (bytes(2) + _near(-30, 8)) * 49
    return {
        "seed-front-chord": _bind_deform_seed(params=1, mode=0, count=48, refine=True, ramp=0),
        "seed-behind-uniform": _bind_deform_seed(params=0, mode=1, count=20, refine=True, ramp=1,
                                                 vertex=bytes([0]) + _near(50) + bytes(1),
                                                 pose=curl),
        "seed-parallel-paper": _bind_deform_seed(params=2, mode=2, count=30, refine=False, ramp=2,
                                                 pose=curl + bytes([1]) + bytes(3) + bytes([0])),
        "seed-near-palm": bytes(75) + bytes(1) + bytes([1, 1]) + bytes(3) + bytes([0])
                          + _near(-127, 15) + bytes([12]) + bytes(4 * 12) + bytes(2),
    }


def _core_validate_seeds() -> dict[str, bytes]:
    def seed(n: int, *, mode: int = 0, mapped: int = 0x40, tail: bytes = b"") -> bytes:
        sizes = bytes(4)
        values = bytes(2 * n) + bytes(n) + bytes(n) + bytes([mapped]) * n
        gates = bytes(3)
        projection = bytes([mode]) + bytes(6) + bytes([1, 0])
        vertices = bytes([n]) + bytes(4 * n)
        return bytes([n]) + sizes + values + gates + projection + vertices + tail
    return {
        "seed-central": seed(10),
        "seed-parallel-posed": seed(16, mode=1, tail=bytes([1]) + _near(20, 9) * 10),
        "seed-unmapped": seed(5, mapped=0x10),
        "seed-empty": seed(0),
    }


SEEDS = {
    **IMPORT_SEEDS,
    "log": _log_seeds,
    "log_gz": _log_gz_seeds,
    "csv": _csv_seeds,
    "osc": _osc_seeds,
    "cyberglove": _cyberglove_seeds,
    "fastrak": _fastrak_seeds,
    "flock": _flock_seeds,
    "core_bind_deform": _core_bind_deform_seeds,
    "core_validate": _core_validate_seeds,
}


def main(root: Path = CORPUS) -> None:
    for target, make in SEEDS.items():
        folder = root / target
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in make().items():
            (folder / name).write_bytes(data)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else CORPUS)

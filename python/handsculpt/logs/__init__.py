"""Glove logs: record live sources to a file, read them back, replay them, and import CSV files
written by other glove software (raw sensor bytes, or joint angles through an angle map).

The log format, "HSLOG" versions 1, 2 and 3
===========================================
A log is UTF-8 text, one record per line, lines ended by LF. A path ending in ``.gz`` is written
gzip-compressed; the reader recognises gzip by its magic bytes, whatever the name. The writer
writes bytes, so a log is the same file on every system; the reader also takes CRLF line ends and
a UTF-8 byte order mark, as a log saved by a Windows editor has them.

Line 1, the header: the magic ``#handsculpt-log``, one space, then one JSON object on the same
line::

    #handsculpt-log {"format":"HSLOG","version":1,"kind":"glove","device":"CyberGlove II",
                     "sensors":22,"units":"cm","rate_hz":100.0,"clock":"monotonic",
                     "created":"2025-01-01T12:00:00Z","calibration":{...},"hand_model":{...}}

  format     "HSLOG"
  version    1, 2 or 3; a reader refuses versions it does not know. Version 2 adds the kinds
             "angles" and "tracker"; glove and joints lines are the same in both, so the writer
             marks glove and joints logs 1 (a HandSculpt from before version 2 reads them) and
             angles and tracker logs 2. A version 1 header with a version 2 kind is refused.
             Version 3 is the two-hand log (below), and only it: a log of one hand is still
             written as version 1 or 2, so an older HandSculpt reads it.
  kind       "glove" (raw sensor bytes), "joints" (hand joints from a network tracker), and in
             version 2 "angles" (calibrated joint angles, degrees) or "tracker" (wrist poses)
  hand       "left" or "right": the hand the log is of. Optional: a log without it (every log
             before hand ids) is the hand its hand_model's "handedness" says, else "right"; where
             both are there they must agree (`format.log_hand` is the one rule). The importers
             always write it, LogWriter when given hand=.
  sensors    glove logs: sensor bytes per sample (18 or 22 for a CyberGlove); angles logs: 22
  sensors_given
             angles logs: the names (hand.SENSOR_NAMES) of the sensors the source measured; the
             others hold the hand model's neutral angle (hand.NEUTRAL_ANGLES). Default: all 22
  station    tracker logs: the tracker's station number, or null
  joints     joints logs: joints per sample; layout: their layout ("mediapipe21", "openxr26",
             "grid5x5"), or null
  device     free text naming the device, or null
  units      the units of positions ("cm", "in", "mm", "m")
  rate_hz    the nominal sample rate, or null
  clock      what the times count: "monotonic" (host time.monotonic() seconds) unless told otherwise
  created    when the log was opened, UTC, ISO 8601
  calibration, hand_model
             opaque JSON objects supplied by the recording application ({} when none)
  anything else the writer was given in `extra`

Every further line is one sample, fields separated by single spaces; numbers are written with
Python's shortest round-trip repr, so they read back bit for bit:

  glove:   TIME SENSORS [X Y Z QW QX QY QZ]
           SENSORS is the sensor bytes as one hexadecimal string, two digits per sensor, in the
           glove's sensor order (22 sensors: 44 digits).
  joints:  TIME X0 Y0 Z0 X1 Y1 Z1 ... [X Y Z QW QX QY QZ]
           3 numbers per joint.
  angles:  TIME A0 ... A21 [X Y Z QW QX QY QZ]          (version 2)
           the 22 joint angles in degrees, in hand.SENSOR_NAMES order.
  tracker: TIME X Y Z QW QX QY QZ                       (version 2)
           the pose is mandatory.

  TIME is seconds, never decreasing from one sample to the next. The optional last seven numbers
  are the wrist (tracker) pose: position in `units`, then a unit quaternion (w, x, y, z); a sample
  either has all seven or none. Lines that start with ``#`` after the header are comments and blank
  lines are ignored.

Two-hand logs (version 3)
-------------------------
One file holds both hands, for one kind (all four kinds may be), with these header changes:

  hands      ["left", "right"] (one or both hand ids, each once, in that order) in place of
             "hand"
  hand_headers
             optional: {"left": {...}, "right": {...}}, the header fields of each hand that the
             other does not share (its hand_model, calibration, device, rate_hz, station,
             sensors_given, an importer's source, take, range_warnings, ...). It may not set the
             shared fields: format, version, kind, sensors, joints, layout, units, clock, created
             (`format.SHARED_KEYS`): every line of the file is read with them.

The header of one hand is the shared fields, then its hand_headers entry, then "hand": that hand
(`header.hand_header`): what a one-hand log of it would have, so each hand reads as a one-hand
log. Every sample line starts with its hand, then the line of the kind as above:

    left 12.5 0a80ff...
    right 12.503 0b81fe... 1.5 -2.0 3.25 1.0 0.0 0.0 0.0

Each hand's times never decrease; the lines of the two hands interleave in time order as they
were recorded (write_hands merges two logs so, the left hand's line first at equal times; a live
recording writes in arrival order, so across hands a line may be slightly earlier than the one
before it, which the reader takes). A tag that is not one of the header's hands is a malformed
line, like a time that steps back within a hand. A reader names every error by file, line and
field as for one hand. read_log needs hand= for a two-hand log (read_hands reads both).

Robustness: the writer only ever writes whole lines and flushes at least every `FLUSH_INTERVAL`
seconds (gzip: with Z_SYNC_FLUSH, so what was flushed can be decompressed without the rest), and
fsyncs on close. A process killed mid-recording therefore leaves a readable log that lacks at most
its last second. The reader treats a final line without its LF as cut off: it drops it and warns
(`LogTruncatedWarning`); a gzip stream without its trailer is read as far as it goes, with the same
warning.

Limits: the reader streams the file (gzip inflated piece by piece), so its memory follows the
samples it keeps, not the size of the file or of what it inflates to. It refuses, as a malformed
line (LogFormatError naming the file, line and field; skipped and counted with on_error="skip"),
a line longer than MAX_LINE_BYTES, a time beyond ±MAX_TIME seconds and a position, joint
coordinate or quaternion component beyond ±MAX_COORDINATE (1e12: past it a value could overflow
float32 on its way into the core), an angle beyond ±MAX_ANGLE degrees (1e4: no joint turns 28
times); it refuses the whole file for a header line longer than
MAX_HEADER_BYTES, JSON nested too deeply for Python's parser, or more than MAX_SENSORS sensors
(MAX_JOINTS joints). Damaged gzip data is reported with the byte offset in the file where zlib
met it. The writer refuses values the reader would refuse. `import_csv` keeps the same limits on
times and pose values after scaling, refuses a line longer than MAX_LINE_BYTES characters, a field
past the csv module's field limit and a used cell that is not UTF-8 (each naming the line), and
scales that are not finite or are zero. The importers (`import_csv_logs`, `import_angles`) follow
the importer interface: path, hand=None, split=True, map=MAP.json; one log per take (a clock
that restarts splits the file, see `takes`), headers with source, hand_model, handedness_source,
wrist, take/takes, sensors_given and range_warnings (joint_ranges: reported, never clipped).

Modules, one per job, each importing only those above it in this list: `format` (constants,
limits, warnings, LogFormatError, GloveLog, the hand ids), `bones` (joints between two samples with
their bone lengths kept, for replay), `writer` (LogWriter, write_log), `recorder` (Recorder),
`header` (the header line), `reader` (read_log), `replay` (Replay, ReplayFrame), `hands`
(read_hands, write_hands, HandsReplay: two hands), `takes` (split_takes: a clock that restarts);
and below them the subpackage `importers`, the importers of other tools' recordings, with their
registry (`importers.FORMATS`): `csv_table` (CsvColumns, read_columns, load_csv_columns: CSV
tables), `csv_import` (import_csv, import_csv_logs), `angle_map` (AngleMap, load_angle_map: the
JSON angle map), `angles_import` (import_angles), and the joint recordings' importers `leap`,
`webxr`, `mediapipe` and `fastrak_capture` with what they share. The CSV importers' names are
also here, as `handsculpt.logs.X`, like the format's; the others are imported on use, from
`handsculpt.logs.importers.X`. A module's private constants (`reader._GZIP_CHUNK`) are only in
the module that reads them, so a test patches them there.
"""

# Names beyond __all__ (`X as X`) are here because the single module had them.
from ..hands import HANDS
from .format import FORMAT as FORMAT
from .format import KINDS as KINDS
from .format import (
    MAGIC,
    MAX_ANGLE,
    MAX_HEADER_BYTES,
    MAX_JOINTS,
    MAX_LINE_BYTES,
    MAX_SENSORS,
    MAX_TIME,
    VERSION,
    VERSIONS,
    CsvRangeWarning,
    GloveLog,
    LogFormatError,
    LogTrailingDataWarning,
    LogTruncatedWarning,
    LogWarning,
)
from .format import POSE_FIELDS as POSE_FIELDS
from .format import POSE_VALUES as POSE_VALUES
from .hands import HandsReplay, read_hands, write_hands
from .importers.angle_map import AngleMap, load_angle_map
from .importers.angles_import import import_angles
from .importers.csv_import import import_csv, import_csv_logs
from .importers.csv_table import CsvColumns, load_csv_columns
from .reader import read_log
from .recorder import Recorder
from .replay import Replay, ReplayFrame
from .takes import split_takes, take_bounds, take_name
from .writer import FLUSH_BYTES as FLUSH_BYTES
from .writer import FLUSH_INTERVAL, LogWriter, write_log

__all__ = [
    "AngleMap",
    "CsvColumns",
    "CsvRangeWarning",
    "FLUSH_INTERVAL",
    "GloveLog",
    "HANDS",
    "HandsReplay",
    "LogFormatError",
    "LogTrailingDataWarning",
    "LogTruncatedWarning",
    "LogWarning",
    "LogWriter",
    "MAGIC",
    "MAX_ANGLE",
    "MAX_HEADER_BYTES",
    "MAX_JOINTS",
    "MAX_LINE_BYTES",
    "MAX_SENSORS",
    "MAX_TIME",
    "Recorder",
    "Replay",
    "ReplayFrame",
    "VERSION",
    "VERSIONS",
    "import_angles",
    "import_csv",
    "import_csv_logs",
    "load_angle_map",
    "load_csv_columns",
    "read_hands",
    "read_log",
    "split_takes",
    "take_bounds",
    "take_name",
    "write_hands",
    "write_log",
]

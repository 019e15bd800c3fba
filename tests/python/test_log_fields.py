"""Glove log lines whose sensor field has the wrong width, on a real file: too few or too many hex
digits is a LogFormatError naming the file, the line and the expected width, or, with
on_error="skip", a counted skip that leaves every other sample as written."""

from __future__ import annotations

import numpy as np
import pytest

from handsculpt.logs import LogFormatError, LogWriter, read_log

SENSORS = 4


def write_with_line(path, bad: str):
    """Five samples, then `bad` as file line 7 (after the header and five samples), then two."""
    raw = np.arange(7 * SENSORS, dtype=np.uint8).reshape(7, SENSORS) + 1
    with LogWriter(path, sensors=SENSORS) as writer:
        for i in range(7):
            writer.write(1.0 + 0.01 * i, raw[i])
    lines = path.read_bytes().split(b"\n")
    lines.insert(6, bad.encode("ascii"))
    path.write_bytes(b"\n".join(lines))
    return raw


@pytest.mark.parametrize("digits", [2 * SENSORS - 2, 2 * SENSORS - 1, 2 * SENSORS + 1,
                                    2 * SENSORS + 2])
def test_a_sensor_field_of_the_wrong_width_names_the_line(tmp_path, digits):
    path = tmp_path / "glove.hslog"
    write_with_line(path, "1.055 " + "ab" * (digits // 2) + "c" * (digits % 2))
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    message = str(info.value)
    assert info.value.line == 7 and str(path) in message
    assert f"sensors: expected {2 * SENSORS} hex digits ({SENSORS} sensors), got {digits}" \
        in message


@pytest.mark.parametrize("digits", [2 * SENSORS - 2, 2 * SENSORS + 2])
def test_a_sensor_field_of_the_wrong_width_is_skipped_and_counted(tmp_path, digits):
    path = tmp_path / "glove.hslog"
    raw = write_with_line(path, "1.055 " + "ab" * (digits // 2))
    log = read_log(path, on_error="skip")
    assert log.skipped == 1 and [line for line, _ in log.skipped_lines] == [7]
    np.testing.assert_array_equal(log.raw, raw)
    np.testing.assert_array_equal(log.times, 1.0 + 0.01 * np.arange(7))

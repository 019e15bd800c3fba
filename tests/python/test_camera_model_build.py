"""scripts/build_hand_model.py: the model the camera source finds is the one the script builds
(its two models' SHA-256), a build from a wheel is idempotent, and a wrong or broken wheel is a
clear error. Offline: the wheels here are small zips written by the test."""

from __future__ import annotations

import importlib.util
import zipfile
from pathlib import Path

import pytest

from handsculpt.camera import find_model

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "build_hand_model.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("build_hand_model", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_wheel(path: Path, script, models: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as wheel:
        for name, data in models.items():
            wheel.writestr(script.MODELS[name][0], data)
        wheel.writestr(script.LICENSE_IN_WHEEL, "Apache License\nVersion 2.0\n")
    return path


def test_the_installed_model_is_the_scripts(script):
    assert script.task_is_current(find_model())


def test_a_build_from_the_installed_models_is_idempotent(script, tmp_path):
    # A wheel holding the very models of the installed bundle: right hashes, so it builds.
    with zipfile.ZipFile(find_model()) as bundle:
        models = {name: bundle.read(name) for name in script.MODELS}
    wheel = fake_wheel(tmp_path / script.WHEEL, script, models)
    out = tmp_path / "out"
    assert script.main([str(out), "--wheel", str(wheel)]) == 0
    assert script.task_is_current(out / script.TASK)
    notice = (out / (script.TASK + ".NOTICE")).read_text()
    assert "Apache License" in notice and "mediapipe==0.10.21" in notice
    stamp = (out / script.TASK).stat().st_mtime_ns
    assert script.build(out, wheel) == "up to date"
    assert (out / script.TASK).stat().st_mtime_ns == stamp
    # --download-dir finds the wheel by its name, without pip.
    assert script.build(tmp_path / "again", download_dir=tmp_path) == "built"


def test_a_wheel_with_other_models_is_refused(script, tmp_path, capsys):
    wheel = fake_wheel(tmp_path / "w.whl", script, {name: b"not the model" for name in
                                                    script.MODELS})
    assert script.main([str(tmp_path / "out"), "--wheel", str(wheel)]) == 1
    err = capsys.readouterr().err
    assert "palm_detection_full.tflite has SHA-256" in err and "expected 1b14e942" in err
    assert not (tmp_path / "out" / script.TASK).exists()


def test_not_a_wheel_and_a_broken_task(script, tmp_path, capsys):
    broken = tmp_path / "broken.whl"
    broken.write_bytes(b"no zip")
    assert script.main([str(tmp_path / "out"), "--wheel", str(broken)]) == 1
    assert "not the mediapipe 0.10.21 wheel" in capsys.readouterr().err
    assert script.main([str(tmp_path / "out"), "--wheel", str(tmp_path / "none.whl")]) == 1
    assert "no such wheel" in capsys.readouterr().err
    (tmp_path / "bad.task").write_bytes(b"garbage")
    assert not script.task_is_current(tmp_path / "bad.task")

"""handsculpt batch with two hands: a left and a right glove log (--pair) or a two-hand log deform a
sphere held between the palms, with real bpy and real files.

Oracles: the core, independently (hs.bind per hand in local space, P_c d_c along each palm-side
normal, combined by two_hands.TwoHandBinding), the rest mesh, and for one hand the path batch took
before two hands (the Blender library's bind, then hs.deform frame by frame)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, sample  # noqa: E402
from handsculpt.devices.simulated import SimulatedGlove  # noqa: E402
from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.devices.simulated_pair import SimulatedPair  # noqa: E402
from pair_log import write_pair_log  # noqa: E402
from handsculpt.logs import HandsReplay, LogWriter, Replay, read_log, write_hands  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402
from handsculpt.two_hands import TwoHandBinding  # noqa: E402

MM = 0.001            # the default anchor: hand mm -> metres, at the origin
FPS = 30.0
BORDER = 20.0
DC = 250.0
PALM_CM = 8.5         # each wrist this far from the middle, along z: palms 143 mm apart
PUSH_CM = 2.0         # how far a pushing hand moves in over the take
RADIUS_MM = 40.0
PYTHONPATH = str(Path(hs.__file__).parent.parent)
# The hand's pose: the right palm faces +z from z < 0, the left (half a turn about y) faces -z.
ORIENTATION = {"left": (0.0, 0.0, 1.0, 0.0), "right": (1.0, 0.0, 0.0, 0.0)}
SIDE = {"left": 1.0, "right": -1.0}
# Batch places P_c through a float32 Empty: positions agree with the core's to this (metres).
ATOL = 2e-6


def write_hand(path: Path, hand: str, push=lambda t: 0.0, seconds: float = 1.0,
               start: float = 0.0, x_cm: float = 0.0) -> Path:
    """A one-hand glove log (header "hand") of a cupped hand whose wrist sits PALM_CM from the
    middle on its side, moved in by push(t) cm at log time t."""
    model = HandModel(handedness=hand)
    glove = SimulatedGlove(sequence=[("cup", 1.0)], loop=False)
    with LogWriter(path, sensors=22, rate_hz=100.0, hand_model=model.to_dict(),
                   hand=hand) as writer:
        for t in start + np.arange(0.0, seconds, 0.01):
            z = SIDE[hand] * (PALM_CM - push(float(t)))
            writer.write(float(t), glove.raw_at(float(t - start)), position=(x_cm, 0.0, z),
                         orientation=ORIENTATION[hand])
    return path


def pushing(t: float) -> float:
    return PUSH_CM * t


def late_push(t: float) -> float:
    return 1.5 * PUSH_CM * max(t - 0.3, 0.0)


def pair(root: Path, stem: str, left=lambda t: 0.0, right=lambda t: 0.0, **right_kw):
    return (write_hand(root / f"{stem}.left.hslog", "left", left),
            write_hand(root / f"{stem}.right.hslog", "right", right, **right_kw))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("two_hands")
    squeeze = pair(root, "squeeze", pushing, pushing)
    left_only = pair(root, "leftonly", left=late_push)
    centers = [hs.HandSurface(hs.extend_grid(Replay(p).grids_at([0.0])[0], BORDER)).palm_center
               for p in squeeze]
    middle = 0.5 * (np.asarray(centers[0]) + np.asarray(centers[1]))
    vertices, faces = sample.uv_sphere(1500, middle * MM, RADIUS_MM * MM)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    return {"root": root, "squeeze": squeeze, "left_only": left_only, "mesh": mesh,
            "middle_mm": middle, "vertices": vertices.astype(np.float32)}


def run(logs, mesh, out, pair_logs=True, resume=False, n_jobs=1, **kw):
    jobs = batch.make_jobs(logs, mesh, out, batch.BatchSettings(**kw), pair=pair_logs)
    return batch.run_batch(jobs, n_jobs=n_jobs, resume=resume, quiet=True)


def cli(*args, env=None):
    full_env = dict(os.environ, PYTHONPATH=PYTHONPATH, **(env or {}))
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=full_env, cwd=Path(args[0]).parent, capture_output=True,
                          text=True, timeout=120)


def core_frames(logs, rest: np.ndarray, rule: str = "distance"):
    """The two-hand frames from the core alone: each hand of logs (what HandsReplay takes)
    bound in local (= world) space at the union's first frame, P_c d_c along its palm-side
    normal; TwoHandBinding combines them."""
    replays = HandsReplay(logs).replays
    start = min(r.start for r in replays.values())
    end = max(r.end for r in replays.values())
    times = start + np.arange(int(np.floor((end - start) * FPS + 1e-9)) + 1) / FPS
    grids = {h: r.grids_at(times) for h, r in replays.items()}
    bindings, surfaces, projections = {}, {}, {}
    for h, r in replays.items():
        grid7_mm = hs.extend_grid(grids[h][0], BORDER)
        u, v = hs.chord_parameters(grid7_mm * MM)
        hand = hs.HandSurface(grid7_mm, u, v)
        sign = r.hand()[0].palm_sign
        surfaces[h] = hs.HandSurface(grid7_mm * MM, u, v)
        projections[h] = hs.CentralProjection(
            (np.asarray(hand.palm_center) + DC * sign * np.asarray(hand.palm_normal)) * MM)
        bindings[h] = hs.bind(rest, surfaces[h], projections[h], refine=True, ramp="linear")
    both = TwoHandBinding(bindings, rule)
    frames = []
    for k in range(len(times)):
        for h, surface in surfaces.items():
            surface.refit(hs.extend_grid(grids[h][k], BORDER) * MM)
        frames.append(both.deform(rest, surfaces, projections))
    return np.array(frames), bindings


def width_between_palms(frame: np.ndarray, middle_mm: np.ndarray) -> float:
    """The sphere's extent along z (mm) among the vertices within 8 mm of the line joining the
    palm centres (the z axis through the middle)."""
    pts = np.asarray(frame, np.float64) / MM
    near = np.hypot(pts[:, 0] - middle_mm[0], pts[:, 1] - middle_mm[1]) < 8.0
    assert near.sum() >= 2
    return float(pts[near, 2].max() - pts[near, 2].min())


def hands_of(logs) -> dict:
    return dict(zip(("left", "right"), logs))


# ---------------------------------------------------------------------------------------------


def test_a_squeeze_between_the_palms(data, tmp_path):
    results = run(data["squeeze"], data["mesh"], tmp_path)
    (result,) = results
    assert result.ok, result.error
    assert result.name == "squeeze" and result.hands.startswith("hands left + right")
    _, frames = batch.read_pc2(tmp_path / "squeeze.pc2")
    rest = data["vertices"]
    expected, bindings = core_frames(hands_of(data["squeeze"]), rest)
    assert frames.shape == expected.shape == (30, len(rest), 3)    # t = 0 .. 0.99 s
    np.testing.assert_allclose(frames, expected, atol=ATOL)
    np.testing.assert_allclose(frames[0], rest, atol=ATOL)           # frame 0: the rest mesh
    # Each palm pushes 20 mm in: the sphere is squeezed between them, not carried.
    before = width_between_palms(frames[0], data["middle_mm"])
    after = width_between_palms(frames[-1], data["middle_mm"])
    assert after < before - 20.0, (before, after)
    figures = result.figures
    both = np.asarray(bindings["left"].mapped) | np.asarray(bindings["right"].mapped)
    assert abs(figures.mapped - int(both.sum())) <= 3
    for h in ("left", "right"):
        assert abs(figures.mapped_by_hand[h] - bindings[h].mapped_count) <= 3
        assert figures.mapped_by_hand[h] > len(rest) // 5
    assert figures.largest_mm > 10.0
    manifest = json.loads((tmp_path / "squeeze.json").read_text())
    assert manifest["fingerprint"]["hands"] == ["left", "right"]
    assert manifest["fingerprint"]["blend_rule"] == "distance"
    assert set(manifest["checks"]["mapped_by_hand"]) == {"left", "right"}
    assert "by either hand (left " in figures.line()


def test_a_two_hand_log_is_the_pair_it_was_written_from(data, tmp_path):
    left, right = data["squeeze"]
    both = tmp_path / "both.hslog.gz"
    write_hands({"left": read_log(left), "right": read_log(right)}, both)
    (paired,) = run(data["squeeze"], data["mesh"], tmp_path / "pair")
    (single,) = run([both], data["mesh"], tmp_path / "one", pair_logs=False)
    assert paired.ok and single.ok, (paired.error, single.error)
    assert single.hands == "hands left + right (both.hslog.gz)"
    assert (tmp_path / "one" / "both.pc2").read_bytes() == \
        (tmp_path / "pair" / "squeeze.pc2").read_bytes()
    assert single.figures.mapped_by_hand == paired.figures.mapped_by_hand
    # On the command line: one log, both hands; the summary names them.
    proc = cli(both, "--mesh", data["mesh"], "--out", tmp_path / "cli")
    assert proc.returncode == 0, proc.stderr
    assert "both: 30 frames x 1,510 vertices" in proc.stderr
    assert "hands left + right (both.hslog.gz)" in proc.stderr
    assert (tmp_path / "cli" / "both.pc2").read_bytes() == \
        (tmp_path / "pair" / "squeeze.pc2").read_bytes()


def test_the_built_in_two_hand_sequence(tmp_path):
    """The demo's SimulatedPair (the left hand holds, the right pushes towards it and back) as a
    two-hand log on disk deforms a ball between the palms: the left region holds still, the
    ball narrows between the palms at the squeeze and is whole again at the end."""
    pair = SimulatedPair.default()
    log = write_pair_log(pair, tmp_path / "pair.hslog", fps=20.0)
    vertices, faces = sample.uv_sphere(1500, np.zeros(3), 45.0 * MM)
    write_ply(tmp_path / "ball.ply", vertices, faces)
    (result,) = run([log], tmp_path / "ball.ply", tmp_path / "out", pair_logs=False)
    assert result.ok, result.error
    assert result.hands == "hands left + right (pair.hslog)"
    _, frames = batch.read_pc2(tmp_path / "out" / "pair.pc2")
    rest = vertices.astype(np.float32)
    expected, bindings = core_frames(log, rest)
    np.testing.assert_allclose(frames, expected, atol=ATOL)
    np.testing.assert_allclose(frames[0], rest, atol=ATOL)
    right = np.asarray(bindings["right"].mapped)
    assert 0 < right.sum() < len(rest)
    np.testing.assert_allclose(frames[:, ~right], np.broadcast_to(rest[~right],
                                                                  frames[:, ~right].shape),
                               atol=ATOL)                       # the still left hand's part
    squeeze = int(np.argmax(pair.level_at(np.arange(len(frames)) / FPS)))   # batch at 30 fps
    x = np.asarray(frames, np.float64)[..., 0] / MM
    near = np.hypot(rest[:, 1], rest[:, 2]) / MM < 8.0          # along the palms' axis (x)
    width = x[:, near].max(axis=1) - x[:, near].min(axis=1)
    # The right palm pushed 40 mm in, the left held: the ball narrows (by how much is the rule's).
    assert width[squeeze] < width[0] - 15.0, (width[0], width[squeeze])
    np.testing.assert_allclose(frames[-1], rest, atol=1e-5)     # back at rest: the loop's end


def test_the_blend_rule_option_reaches_the_core(data, tmp_path):
    (result,) = run(data["squeeze"], data["mesh"], tmp_path, blend_rule="border")
    assert result.ok, result.error
    _, frames = batch.read_pc2(tmp_path / "squeeze.pc2")
    expected, _ = core_frames(hands_of(data["squeeze"]), data["vertices"], rule="border")
    np.testing.assert_allclose(frames, expected, atol=ATOL)
    distance, _ = core_frames(hands_of(data["squeeze"]), data["vertices"])
    assert np.abs(distance[-1] - expected[-1]).max() > 1e-3      # the rules do differ here
    with pytest.raises(ValueError, match="blend_rule"):
        batch.BatchSettings(blend_rule="max")


def test_only_the_left_hand_moved(data, tmp_path):
    (result,) = run(data["left_only"], data["mesh"], tmp_path)
    assert result.ok, result.error
    _, frames = batch.read_pc2(tmp_path / "leftonly.pc2")
    rest = data["vertices"]
    expected, bindings = core_frames(hands_of(data["left_only"]), rest)
    np.testing.assert_allclose(frames, expected, atol=ATOL)
    left = np.asarray(bindings["left"].mapped)
    assert 0 < left.sum() < len(rest)
    for frame in frames:                  # what the left hand does not map stays where it was
        np.testing.assert_allclose(frame[~left], rest[~left], atol=ATOL)
    assert np.abs(frames[-1][left] - rest[left]).max() > 5 * MM     # the left region moved
    np.testing.assert_allclose(frames[:9], np.broadcast_to(rest, frames[:9].shape), atol=ATOL)


def test_a_two_hand_job_twice_and_resumed_gives_the_same_bytes(data, tmp_path):
    first = run(data["squeeze"], data["mesh"], tmp_path / "a", formats=("pc2", "ply"))
    # Again, beside another two-hand job in worker processes (--jobs 2).
    again = run([*data["left_only"], *data["squeeze"]], data["mesh"], tmp_path / "b",
                formats=("pc2", "ply"), n_jobs=2)
    assert [r.name for r in again] == ["leftonly", "squeeze"]
    assert first[0].ok and all(r.ok for r in again), (first[0].error, again[1].error)
    reference = (tmp_path / "a" / "squeeze.pc2").read_bytes()
    assert (tmp_path / "b" / "squeeze.pc2").read_bytes() == reference
    plys = sorted((tmp_path / "a" / "squeeze_ply").glob("*.ply"))
    assert len(plys) == 30
    for ply in plys:
        assert (tmp_path / "b" / "squeeze_ply" / ply.name).read_bytes() == ply.read_bytes()
    # Stopped dead after 7 frames, then resumed from the command line: the same bytes.
    left, right = data["squeeze"]
    out = tmp_path / "c"
    stopped = cli(left, right, "--pair", "--mesh", data["mesh"], "--out", out,
                  env={batch.STOP_AFTER_ENV: "7"})
    assert stopped.returncode == batch.STOP_EXIT_CODE, stopped.stderr
    assert (out / "squeeze.pc2.part").exists() and not (out / "squeeze.pc2").exists()
    resumed = cli(left, right, "--pair", "--mesh", data["mesh"], "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed at frame 7" in resumed.stderr
    assert "hands left + right (squeeze.left.hslog, squeeze.right.hslog)" in resumed.stderr
    assert "by either hand (left " in resumed.stderr
    assert (out / "squeeze.pc2").read_bytes() == reference
    skipped = run(data["squeeze"], data["mesh"], out, resume=True)
    assert skipped[0].ok and skipped[0].skipped
    # Another rule is another job's output: not skipped, rewritten.
    other = run(data["squeeze"], data["mesh"], out, resume=True, blend_rule="sum")
    assert other[0].ok and not other[0].skipped


def _one_hand_the_old_way(log: Path, mesh: Path) -> bytes:
    """The PC2 bytes of a one-hand job as batch made them before two hands: the mesh loaded,
    the default anchor, P_c placed and the object bound by the Blender library at the first
    sample, then hs.deform of every frame with the bind's surface refitted."""
    import handsculpt.blender as hsb
    from handsculpt.batch.mesh import load_mesh
    from handsculpt.blender._common import (BindSettings, local_from_anchor, read_positions,
                                            transform_points)

    replay = Replay(log)
    model, calibration = replay.hand()
    times = batch.frame_times(replay.start, replay.end, FPS)
    grids = replay.grids_at(times, model=model, calibration=calibration)
    obj = load_mesh(mesh)
    anchor = hsb.ensure_anchor()
    settings = BindSettings()
    hsb.place_center(anchor, grids[0], settings, palm_sign=model.palm_sign)
    binding = hsb.bind_object(obj, anchor, grids[0], settings, palm_sign=model.palm_sign)
    rest = read_positions(obj.data)
    matrix = local_from_anchor(obj, anchor)
    projection = hs.CentralProjection(np.asarray(binding.projection.center, np.float64))
    surface = hs.HandSurface(transform_points(matrix, hs.extend_grid(grids[0], BORDER)),
                             np.asarray(binding.params_u), np.asarray(binding.params_v))
    out = [batch.pc2_header(len(rest), len(times), replay.start * FPS)]
    for grid in grids:
        surface.refit(transform_points(matrix, hs.extend_grid(grid, BORDER)))
        out.append(hs.deform(binding, rest, surface, projection).astype("<f4").tobytes())
    hsb.unbind_object(obj)
    return b"".join(out)


def test_a_one_hand_job_is_unchanged_byte_for_byte(data, tmp_path):
    right = data["squeeze"][1]
    for hand_log in (right, data["squeeze"][0]):         # a right and a left one-hand log
        out = tmp_path / Path(hand_log).name
        (result,) = run([hand_log], data["mesh"], out, pair_logs=False)
        assert result.ok, result.error
        assert result.hands == "" and result.figures.mapped_by_hand is None
        name = batch.log_stem(str(hand_log))
        assert (out / f"{name}.pc2").read_bytes() == _one_hand_the_old_way(hand_log, data["mesh"])
        manifest = json.loads((out / f"{name}.json").read_text())
        assert set(manifest["fingerprint"]) == {"version", "log", "log_sha256", "mesh",
                                                "mesh_size", "mesh_mtime_ns", "settings",
                                                "frames"}
        assert "blend_rule" not in manifest["fingerprint"]["settings"]
        assert "mapped_by_hand" not in manifest["checks"]
    # --pair leaves a log without .left / .right a one-hand job of its own.
    jobs = batch.make_jobs([data["mesh"].parent / "x.hslog"], data["mesh"], tmp_path,
                           batch.BatchSettings(), pair=True)
    assert [(j.name, j.right_log) for j in jobs] == [("x", None)]


def test_bad_pairs(data, tmp_path):
    root = tmp_path
    # Two left logs: the one named right says in its header that it is a left hand. The run
    # is refused before anything runs (docs/batch-two-hands.md: exit status 2, both files named).
    write_hand(root / "dup.left.hslog", "left")
    write_hand(root / "dup.right.hslog", "left")
    with pytest.raises(batch.UsageError) as refused:
        run([root / "dup.left.hslog", root / "dup.right.hslog"], data["mesh"], root / "o1")
    assert "dup.right.hslog: paired as the right hand with" in str(refused.value)
    assert "dup.left.hslog" in str(refused.value)
    assert "header says it is the left hand" in str(refused.value)
    assert not (root / "o1").exists()
    proc = cli(root / "dup.left.hslog", root / "dup.right.hslog", "--pair", "--mesh",
               data["mesh"], "--out", root / "o1")
    assert proc.returncode == 2, proc.stderr
    assert "error: argument --pair: " in proc.stderr and "Traceback" not in proc.stderr
    assert f"{root / 'dup.right.hslog'}: paired as the right hand with " \
        f"{root / 'dup.left.hslog'} (--pair, by its name), but its header says it is the " \
        "left hand" in proc.stderr, proc.stderr
    assert not (root / "o1").exists()
    # Different durations are fine: the range is their union, the shorter hand holds at its end.
    write_hand(root / "short.left.hslog", "left", pushing)
    write_hand(root / "short.right.hslog", "right", pushing, seconds=0.5)
    (result,) = run([root / "short.left.hslog", root / "short.right.hslog"], data["mesh"],
                    root / "o2")
    assert result.ok, result.error
    _, frames = batch.read_pc2(root / "o2" / "short.pc2")
    assert len(frames) == 30
    expected, _ = core_frames({"left": root / "short.left.hslog",
                               "right": root / "short.right.hslog"}, data["vertices"])
    np.testing.assert_allclose(frames, expected, atol=ATOL)
    # No overlap: an error naming both files.
    write_hand(root / "apart.left.hslog", "left")
    write_hand(root / "apart.right.hslog", "right", start=2.0)
    (result,) = run([root / "apart.left.hslog", root / "apart.right.hslog"], data["mesh"],
                    root / "o3")
    assert not result.ok and "do not overlap" in result.error
    assert "apart.left.hslog spans t = 0 .. 0.99 s" in result.error
    assert "apart.right.hslog spans t = 2 .. 2.99 s" in result.error
    assert not (root / "o3" / "apart.pc2").exists()
    # A left log without its right one: refused before any job, naming it.
    with pytest.raises(ValueError, match=r"alone\.left\.hslog: --pair found no right log"):
        batch.make_jobs([root / "alone.left.hslog"], data["mesh"], root, batch.BatchSettings(),
                        pair=True)
    proc = cli(root / "alone.left.hslog", "--pair", "--mesh", data["mesh"], "--out", root / "o4")
    assert proc.returncode == 2 and "argument --pair: " in proc.stderr
    assert "alone.left.hslog" in proc.stderr
    # A plan past the limits is explained for each hand.
    jobs = batch.make_jobs(data["squeeze"], data["mesh"], root / "o6", batch.BatchSettings(),
                           batch.PlanLimits(max_frames=10), pair=True)
    (result,) = batch.run_batch(jobs, quiet=True)
    assert not result.ok and "squeeze.right.hslog: refused before writing anything" in result.error
    assert "the plan is 30 frames" in result.error and "--max-frames 30" in result.error
    assert "The left hand: The log's 100 samples span t = 0 .. 0.99 s. The right hand: The " \
        "log's 100 samples" in result.error
    # The earlier method is one hand's.
    (result,) = run(data["squeeze"], data["mesh"], root / "o5", method="earlier")
    assert not result.ok and "--method earlier binds one hand only" in result.error


def test_pair_sides_that_are_not_one_hand_are_refused(data, tmp_path):
    """A --pair side must be one hand's log: a two-hand log named STEM.left is refused (its
    right hand would be dropped), and so is a tracker log (it has no hand: named as such, not
    as "the right hand" its header's default says); exit status 2 before anything runs."""
    left, right = data["squeeze"]
    both = tmp_path / "both.left.hslog"
    write_hands({"left": read_log(left), "right": read_log(right)}, both)
    partner = write_hand(tmp_path / "both.right.hslog", "right")
    wrist = tmp_path / "wrist.left.hslog"
    with LogWriter(wrist, kind="tracker", rate_hz=100.0, hand="right") as w:  # as FASTRAK's
        for t in np.arange(0.0, 1.0, 0.01):
            w.write_pose(float(t), (0.0, 0.0, 10.0), (1.0, 0.0, 0.0, 0.0))
    hand_less = tmp_path / "bare.left.hslog"
    with LogWriter(hand_less, kind="tracker", rate_hz=100.0) as w:            # no "hand"
        for t in np.arange(0.0, 1.0, 0.01):
            w.write_pose(float(t), (0.0, 0.0, 10.0), (1.0, 0.0, 0.0, 0.0))
    wrist_right = shutil.copyfile(right, tmp_path / "wrist.right.hslog")
    bare_right = shutil.copyfile(right, tmp_path / "bare.right.hslog")
    tracked = shutil.copyfile(left, tmp_path / "tracked.left.hslog")
    tracked_right = shutil.copyfile(hand_less, tmp_path / "tracked.right.hslog")
    cases = [
        ((both, partner), f"{both}: a two-hand log (hands left and right), named as the left "
         f"hand of a pair with {partner}: one side of a pair holds one hand, and --pair would "
         "drop its other"),
        ((wrist, wrist_right), f"{wrist}: a tracker log (wrist poses only) has no hand, so it "
         f"cannot be the left hand of a pair with {wrist_right}"),
        ((hand_less, bare_right), f"{hand_less}: a tracker log (wrist poses only) has no hand"),
        ((tracked, tracked_right), f"{tracked_right}: a tracker log (wrist poses only) has no "
         f"hand, so it cannot be the right hand of a pair with {tracked}"),
    ]
    for n, (files, message) in enumerate(cases):
        out = tmp_path / f"o{n}"
        with pytest.raises(batch.UsageError, match="^argument --pair: ") as refused:
            run(list(files), data["mesh"], out)
        assert message in str(refused.value)
        proc = cli(*files, "--pair", "--mesh", data["mesh"], "--out", out)
        assert proc.returncode == 2, proc.stderr
        assert f"handsculpt batch: error: argument --pair: " in proc.stderr, proc.stderr
        assert message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert "header says" not in proc.stderr, proc.stderr
        assert not out.exists()
    # A two-hand log on its own, without --pair's name, is still both hands' job.
    (result,) = run([both], data["mesh"], tmp_path / "alone", pair_logs=False)
    assert result.ok and result.hands.startswith("hands left + right"), result


def test_pair_given_right_before_left_joins_them_as_left_right(data, tmp_path):
    """The order on the command line does not matter: the job's first log is the left one,
    its label and its frames those of the pair given left first."""
    left, right = data["squeeze"]
    jobs = batch.make_jobs([right, left], data["mesh"], tmp_path, batch.BatchSettings(),
                           pair=True)
    assert [(j.name, Path(j.log).name, Path(j.right_log).name) for j in jobs] == \
        [("squeeze", "squeeze.left.hslog", "squeeze.right.hslog")]
    assert batch.make_jobs([left, right], data["mesh"], tmp_path, batch.BatchSettings(),
                           pair=True) == jobs
    (result,) = run([right, left], data["mesh"], tmp_path / "rl")
    assert result.ok, result.error
    assert result.hands == "hands left + right (squeeze.left.hslog, squeeze.right.hslog)"
    (first,) = run([left, right], data["mesh"], tmp_path / "lr")
    assert (tmp_path / "rl" / "squeeze.pc2").read_bytes() == \
        (tmp_path / "lr" / "squeeze.pc2").read_bytes()
    # Among other logs: the pair's job comes where its first file is; the others keep theirs.
    other = data["left_only"][0]
    jobs = batch.make_jobs([data["mesh"].parent / "x.hslog", right, other, left,
                            data["left_only"][1]], data["mesh"], tmp_path,
                           batch.BatchSettings(), pair=True)
    assert [(j.name, Path(j.log).name, j.right_log and Path(j.right_log).name)
            for j in jobs] == [("x", "x.hslog", None),
                               ("squeeze", "squeeze.left.hslog", "squeeze.right.hslog"),
                               ("leftonly", "leftonly.left.hslog", "leftonly.right.hslog")]


def test_strict_names_the_hand_that_maps_nothing(data, tmp_path):
    # The left hand half a metre to the side: it maps no vertex; the right squeezes alone.
    left = write_hand(tmp_path / "aside.left.hslog", "left", x_cm=50.0)
    right = write_hand(tmp_path / "aside.right.hslog", "right", pushing)
    (result,) = run([left, right], data["mesh"], tmp_path / "warn")
    assert result.ok, result.error
    assert result.figures.mapped_by_hand["left"] == 0
    assert result.figures.mapped_by_hand["right"] > 0
    warning = next(w for w in result.warnings if "map onto the left hand" in w)
    assert "the left hand sculpts (nearly) nothing" in warning
    jobs = batch.make_jobs([left, right], data["mesh"], tmp_path / "strict",
                           batch.BatchSettings(), strict=True, pair=True)
    (result,) = batch.run_batch(jobs, quiet=True)
    assert not result.ok and "--strict" in result.error
    assert f"0 of {len(data['vertices']):,} vertices (0.00%) map onto the left hand" in \
        result.error
    assert "aside.left.hslog + " in result.error

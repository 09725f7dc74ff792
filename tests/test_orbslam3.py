"""ORB-SLAM3 from Python (slam.backend=orbslam3): the vocabulary, the settings and input checks, the child
process and its crash report, the backend table, and slam.py end to end on synthetic, TUM and KITTI frames.

CI installs the `orbslam3` extra (it is in `dev`); the tests that run ORB-SLAM3 itself skip where pyorbslam3
does not import. Nothing here downloads: vocabularies are built from a few training images (cached per
session).
"""

from __future__ import annotations

import gzip
import json
import sys

import cv2
import numpy as np
import pytest

from cream.data.synthetic import WorldSpec, render_scene
from cream.errors import CreamError
from cream.pose.ate import ate
from cream.pose.orbslam import OrbExtractor, check_camera, check_input, write_orbslam_folder
from cream.pose.orbslam3 import FrameState, annotate, run_orbslam3
from cream.pose.slam_backends import BACKENDS, resolve_backend
from cream.pose.sources import load_sequence
from cream.pose.vocabulary import (
    VocabularyParams,
    build_tree,
    check_vocabulary,
    hamming_matrix,
    majority,
)
from cream.pose.vocabulary_cache import vocabulary_for
from cream.settings.slam_keys import sequence_settings
from cream.tasks.slam import slam
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.data import kitti_odometry_of_scene, tum_folder_of_scene

SYNTHETIC = {"name": "synthetic", "seed": 0, "hfov_deg": 60.0, "frames_per_scene": 12, "fps": 2.0}
SYNTHETIC |= {"scenes": {"train": 100, "val": 10, "test": 10}, "rgb_noise": 0.01, "root": "anywhere"}
SMALL_VOCAB = VocabularyParams(images=12)  # one training room: about 2 s to build
VGA_THIRD = ["sequence.height=240", "sequence.width=320"]  # ORB-SLAM3 initialises at 320x240 (not 64x48)


def needs_orbslam3():
    return pytest.importorskip("pyorbslam3", reason="the orbslam3 extra (pip install -e '.[orbslam3]')")


def walk(frames: int = 30, height: int = 240, width: int = 320):
    return load_sequence(
        sequence_settings(
            dict(
                source="synthetic", seed=0, height=height, width=width, frames=frames, fps=30.0, split="test"
            )
            | {"scene": 0, "gaze": "objects"}
        )
    )


@pytest.fixture(scope="session")
def vocabulary(data_dir):
    """A vocabulary built from one synthetic training room at 320x240, cached in the session's data folder."""
    path, meta = vocabulary_for(SYNTHETIC, 240, 320, SMALL_VOCAB, data_dir / "orb_vocabulary")
    return path


# ------------------------------------------------------------------------------------------ the vocabulary
def clustered_descriptors(n_centres: int = 6, per: int = 40, flips: int = 6, seed: int = 0):
    rng = np.random.default_rng(seed)
    centres = rng.integers(0, 256, (n_centres, 32), dtype=np.uint8)
    bits = np.repeat(np.unpackbits(centres, axis=1), per, axis=0)
    for row in bits:
        row[rng.choice(256, flips, replace=False)] ^= 1
    return np.packbits(bits, axis=1), np.arange(len(bits)) % 7  # 7 "images"


def test_hamming_and_majority_against_a_plain_reference():
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 256, (50, 32), dtype=np.uint8), rng.integers(0, 256, (4, 32), dtype=np.uint8)
    ref = np.array([[np.unpackbits(x ^ y).sum() for y in b] for x in a])
    assert np.array_equal(hamming_matrix(a, b), ref)
    bits = np.unpackbits(a[:3], axis=1)
    expected = np.packbits((bits.sum(0) >= 2).astype(np.uint8))
    assert np.array_equal(majority(bits), expected)


def test_built_vocabulary_is_dbow2_text_and_words_hold_their_descriptors(tmp_path):
    desc, image_of = clustered_descriptors()
    vocab = build_tree(desc, image_of, VocabularyParams(k=4, levels=3))
    path = tmp_path / "voc.txt"
    path.write_text(vocab.text())
    assert check_vocabulary(path) == {"k": 4, "L": 3, "scoring": 0, "weighting": 0}
    lines = path.read_text().split("\n")
    assert not path.read_text().endswith("\n")  # DBoW2's loader would read a trailing blank line as a node
    nodes = [ln.split() for ln in lines[1:]]
    assert len(nodes) == len(vocab.parent) - 1 and all(len(n) == 35 for n in nodes)
    depth = [0]
    for n, fields in enumerate(nodes, start=1):
        parent = int(fields[0])
        assert parent < n and all(0 <= int(v) <= 255 for v in fields[2:34])
        depth.append(depth[parent] + 1)
        is_leaf = fields[1] == "1"
        assert is_leaf == (depth[n] == 3)  # every word at depth L (ORB-SLAM's direct index needs the levels)
        assert float(fields[34]) >= 0 and (is_leaf or float(fields[34]) == 0)
    words = vocab.word_of(desc)
    assert vocab.leaf[words].all()
    # a descriptor's word is near it (6 of 256 bits flipped around its planted centre; others are ~128 away)
    assert (
        max(
            hamming_matrix(d[None], vocab.descriptor[w][None])[0, 0] for d, w in zip(desc, words, strict=True)
        )
        <= 16
    )

    def branch(node: int) -> int:  # the top-level node above a word
        while vocab.parent[node] != 0:
            node = int(vocab.parent[node])
        return node

    for planted in np.split(words, 6):  # each planted cluster stays in one top-level branch
        assert len({branch(int(w)) for w in planted}) == 1


def test_vocabulary_cache_is_keyed_by_its_inputs(tmp_path):
    first, meta = vocabulary_for(SYNTHETIC, 120, 160, VocabularyParams(images=2, levels=3), tmp_path)
    again, _ = vocabulary_for(
        SYNTHETIC | {"batch_size": 99}, 120, 160, VocabularyParams(images=2, levels=3), tmp_path
    )
    other, _ = vocabulary_for(SYNTHETIC, 120, 160, VocabularyParams(images=3, levels=3), tmp_path)
    assert first == again != other and meta["images"] == 2 and meta["words"] > 10
    assert json.loads(first.with_suffix(".json").read_text())["params"]["images"] == 2


NODE = b"0 0 " + b"7 " * 32 + b"0.5"  # a node line as DBoW2 writes it


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "no vocabulary file at"),
        (b"", "is empty"),
        (gzip.compress(b"10 6 0 0\n"), "gzip-compressed: extract ORBvoc.txt"),
        (b"\x00\x01\x02\xff" * 20, "not a text vocabulary"),
        (b"hello world\n", "not a DBoW2 text vocabulary: its first line is 'hello world'"),
        (b"10 6 0 9\n0 0 1 2 0.0\n", "expected 'k L scoring weighting'"),
        (b"10 6 0 0\n0 0 1 2 3 0.5\n", "first node line has 6 fields, expected 35"),
        (b"10 6 0 0\n" + NODE + b"\n" + NODE + b"\n0 1 garbage\n", "line 4 is not a node line"),
        (b"10 6 0 0\n" + NODE + b"\n" + NODE.replace(b" 7 ", b" 256 ", 1), "line 3 is not a node line"),
        (b"10 6 0 0\n" + NODE + b"\n\n" + NODE, "line 3 is not a node line"),
    ],
    ids=["missing", "empty", "gzip", "binary", "header", "weighting", "node", "garbage", "byte", "blank"],
)
def test_vocabulary_in_the_wrong_format_is_one_line(tmp_path, content, match):
    path = tmp_path / "ORBvoc.txt"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CreamError, match=match) as err:
        check_vocabulary(path)
    assert "\n" not in str(err.value) and "slam.vocabulary" in str(err.value)


# -------------------------------------------------------------------------------- settings and input checks
def test_orb_extractor_is_orb_slams_at_640x480_and_scaled_below():
    assert OrbExtractor.scaled(640, 480) == OrbExtractor(
        features=1000, scale_factor=1.2, levels=8, ini_fast=20, min_fast=7
    )
    assert OrbExtractor.scaled(320, 240) == OrbExtractor(
        features=1000, scale_factor=1.2, levels=8, ini_fast=10, min_fast=4
    )
    assert OrbExtractor.scaled(160, 120) == OrbExtractor(
        features=1000, scale_factor=1.2, levels=4, ini_fast=8, min_fast=3
    )
    assert OrbExtractor.scaled(1241, 376).features == 1519  # KITTI: more pixels, more features
    assert OrbExtractor.scaled(160, 120, features=600, levels=None).features == 600


def test_orbslam3_settings_file_is_the_orbslam2_one_with_a_camera_type(tmp_path):
    seq = walk(frames=3, height=120, width=160)
    summary = write_orbslam_folder(
        tmp_path,
        zip(seq.frames(), seq.gt_depths(), strict=True),
        seq.timestamps,
        seq.K,
        seq.fps,
        10.0,
        gt_depths=seq.gt_depths(),
    )
    two, three = (tmp_path / "orbslam2.yaml").read_text(), (tmp_path / "orbslam3.yaml").read_text()
    assert three.replace('Camera.type: "PinHole"\n', "") == two
    fs = cv2.FileStorage(str(tmp_path / "orbslam3.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("Camera.type").string() == "PinHole" and fs.getNode("ORBextractor.nLevels").real() == 4
    assert summary["extractor"] == {
        "features": 1000,
        "scale_factor": 1.2,
        "levels": 4,
        "ini_fast": 8,
        "min_fast": 3,
    }
    gt_lines = (tmp_path / "associations_gt.txt").read_text().split()
    assert gt_lines[3].startswith("depth_gt/") and (tmp_path / gt_lines[3]).is_file()


def test_settings_check_refuses_160x120_with_too_few_features():
    seq = walk(frames=5, height=120, width=160)
    frames = list(seq.frames())
    scaled = OrbExtractor.scaled(160, 120)
    assert check_input(seq.name, frames, len(seq), seq.K, scaled, ["rgbd", "mono"])["max"] > 500
    few = OrbExtractor.scaled(160, 120, features=400)
    with pytest.raises(
        CreamError, match="slam.orb.features=400: .* RGB-D initialisation needs more than 500"
    ):
        check_input(seq.name, frames, len(seq), seq.K, few, ["rgbd"])
    orbslam2_defaults = OrbExtractor()  # FAST 20 and 8 levels: about 215 keypoints at 160x120
    with pytest.raises(
        CreamError, match=r"at 160x120: ORB finds at most \d+ keypoints .* sequence.height=240"
    ) as e:
        check_input(seq.name, frames, len(seq), seq.K, orbslam2_defaults, ["rgbd"])
    assert "\n" not in str(e.value)
    with pytest.raises(CreamError, match="has 2 frame\\(s\\): ORB-SLAM3 needs at least 3"):
        check_input(seq.name, frames, 2, seq.K, scaled, ["rgbd"])


@pytest.mark.parametrize(
    "change, match",
    [
        ({(0, 1): 3.0}, "skew 3"),
        ({(0, 0): -5.0}, "focal lengths"),
        ({(0, 2): 500.0}, "principal point"),
        ({(2, 2): 0.0}, "not a pinhole matrix"),
    ],
    ids=["skew", "focal", "centre", "matrix"],
)
def test_camera_orbslam3_cannot_take_is_one_line(change, match):
    K = np.array([[200.0, 0, 160], [0, 200.0, 120], [0, 0, 1]])
    for key, value in change.items():
        K[key] = value
    with pytest.raises(CreamError, match=f"a camera ORB-SLAM3 cannot take: .*{match}") as err:
        check_camera(K, 320, 240, "cam")
    assert "\n" not in str(err.value)


def test_tracking_events_from_the_states():
    names = [
        "NOT_INITIALIZED",
        "OK",
        "OK",
        "RECENTLY_LOST",
        "OK",
        "RECENTLY_LOST",
        "LOST",
        "NO_IMAGES_YET",
        "OK",
    ]
    states = [
        FrameState(frame=i, timestamp=i / 30, state=s, tracked_points=100, map_changed=i == 2, ms=1.0)
        for i, s in enumerate(names)
    ]
    annotate(states)
    events = [s.event for s in states]
    assert events == [
        "",
        "initialised",
        "map changed",
        "lost",
        "relocalised",
        "lost",
        "",
        "new map",
        "initialised",
    ]


# -------------------------------------------------------------------------------------------- the backends
@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_every_backend_scores_the_three_table_rows(name):
    rows = BACKENDS[name].rows
    assert [rows[k][1] for k in ("predicted", "gt_depth", "mono")] == ["se3", "se3", "sim3"]


def test_auto_backend_falls_back_to_odometry_without_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyorbslam3", None)  # `import pyorbslam3` raises ImportError
    backend, line = resolve_backend("auto")
    assert backend.name == "odometry" and "pyorbslam3 is not installed" in line and "\n" not in line
    with pytest.raises(CreamError, match="slam.backend=orbslam3 needs the pyorbslam3 package"):
        resolve_backend("orbslam3")
    with pytest.raises(
        CreamError, match="unknown slam.backend 'orbslam2' \\(valid: auto, odometry, orbslam3\\)"
    ):
        resolve_backend("orbslam2")


def test_without_the_extra_slam_runs_the_odometry_and_says_so(tmp_path, data_dir, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyorbslam3", None)
    tiny = ["sequence.height=48", "sequence.width=64", "sequence.frames=8", "mono=false"]
    report = slam(compose_cfg(tiny, tmp_path, data_dir, name="slam"))
    assert report["backend"] == "odometry" and set(report["runs"]) == {"predicted", "gt_depth"}
    said = [ln for ln in capsys.readouterr().out.splitlines() if "SLAM backend" in ln]
    assert said == [
        "SLAM backend: cream's built-in odometry (OpenCV RGB-D odometry, essential-matrix monocular "
        "baseline) [slam.backend=auto: pyorbslam3 is not installed (pip install -e '.[orbslam3]' for "
        "ORB-SLAM3)]"
    ]
    assert "pyorbslam3 is not installed" in (tmp_path / "run" / "table4.md").read_text()


# --------------------------------------------------------------------------------------- ORB-SLAM3 itself
def write_walk(folder, frames: int = 30):
    seq = walk(frames)
    write_orbslam_folder(
        folder, zip(seq.frames(), seq.gt_depths(), strict=True), seq.timestamps, seq.K, seq.fps, 10.0
    )
    return seq


@pytest.mark.slow  # builds a vocabulary and runs ORB-SLAM3 in a child process
def test_orbslam3_rgbd_on_ground_truth_depth_tracks(tmp_path, vocabulary):
    needs_orbslam3()
    seq = write_walk(tmp_path / "seq")
    run = run_orbslam3(
        "gt", "rgbd", tmp_path / "seq", "associations.txt", vocabulary, tmp_path, seq.name, seq.timestamps
    )
    first = run.events()["initialised_at"]
    assert first == 0 and run.lost == [] and len(run.trajectory) == len(seq) == 30
    assert all(s.state in ("OK", "OK_KLT") for s in run.states[first:])  # valid poses after initialisation
    assert len(run.keyframes) >= 1 and ate(run.trajectory, seq.gt, "se3").rmse < 0.02
    assert "Vocabulary loaded" in (tmp_path / "orbslam3" / "gt.log").read_text()  # the built vocabulary loads
    table = (tmp_path / "tracking_gt.tsv").read_text().splitlines()
    assert table[0].startswith("# frame") and table[1].endswith("initialised") and len(table) == 31


@pytest.mark.slow  # builds a vocabulary and runs ORB-SLAM3 in a child process
@pytest.mark.parametrize("how", ["crash", "timeout", "failure"])
def test_a_crash_in_the_child_is_one_line_naming_sequence_and_frame(tmp_path, vocabulary, monkeypatch, how):
    needs_orbslam3()
    seq = write_walk(tmp_path / "seq", frames=12)
    kw = {"associations": "associations.txt"}
    if how == "failure":  # a Python error in the child (here: no frame list), not a signal
        kw["associations"] = "missing.txt"
        match = (
            r"RGB-D \(predicted\) failed \(exit code 1\) on sequence synthetic_test0 while reading its frame"
        )
    elif how == "crash":
        monkeypatch.setenv("CREAM_ORBSLAM3_CRASH_AT", "7")  # the worker kills itself with SIGSEGV there
        match = r"RGB-D \(predicted\) crashed \(killed by SIGSEGV\) on sequence synthetic_test0 at frame 7"
    else:
        monkeypatch.setenv("CREAM_ORBSLAM3_HANG_IN", "loading")  # hangs there, however fast it started
        kw["timeout_s"] = 10.0
        match = (
            r"did not finish within slam.timeout_s=10.0 s on sequence synthetic_test0 while loading the "
            r"vocabulary and settings \(before frame 0\)"
        )
    with pytest.raises(CreamError, match=match) as err:
        run_orbslam3("predicted", "rgbd", tmp_path / "seq", **kw, **where(vocabulary, tmp_path, seq))
    assert "\n" not in str(err.value) and "orbslam3/predicted.log" in str(err.value)


def where(vocabulary, out, seq) -> dict:
    return {"vocabulary": vocabulary, "out": out, "sequence": seq.name, "timestamps": seq.timestamps}


@pytest.mark.slow  # builds a vocabulary and runs ORB-SLAM3 in a child process
def test_a_run_that_never_initialises_has_no_poses_and_says_so(tmp_path, vocabulary):
    needs_orbslam3()
    seq = write_walk(tmp_path / "seq", frames=4)  # monocular needs parallax: 4 frames at 30 fps give none
    run = run_orbslam3(
        "mono", "mono", tmp_path / "seq", "associations.txt", **where(vocabulary, tmp_path, seq)
    )
    assert (
        len(run.trajectory) == 0 and run.lost == [0, 1, 2, 3] and run.tracking_text() == "never initialised"
    )


def orb_cfg(tmp_path, data_dir, extra):
    return compose_cfg(
        ["slam.backend=orbslam3", "slam.vocab.images=12", *extra], tmp_path, data_dir, name="slam"
    )


@pytest.mark.slow  # predicts, writes and runs ORB-SLAM3 three times on 30 frames at 320x240
def test_slam_with_orbslam3_writes_trajectories_states_and_table4(tmp_path, data_dir, vocabulary):
    needs_orbslam3()
    report = slam(orb_cfg(tmp_path, data_dir, [*VGA_THIRD, "sequence.frames=30"]))
    run = tmp_path / "run"
    assert report["backend"] == "orbslam3" and set(report["runs"]) == {"predicted", "gt_depth", "mono"}
    rows = {r["key"]: r for r in json.loads((run / "table4.json").read_text())["rows"]}
    assert rows["gt_depth"]["alignment"] == "se3" and rows["gt_depth"]["rmse"] < 0.02
    assert rows["gt_depth"]["lost"] == 0 and rows["mono"]["alignment"] == "sim3"
    md = (run / "table4.md").read_text()
    assert "ORB-SLAM3 (pyorbslam3" in md and "built from 12 synthetic training images at 320x240" in md
    for key in ("predicted", "gt_depth", "mono"):
        for name in (f"traj_{key}.txt", f"traj_{key}_keyframes.txt", f"tracking_{key}.tsv"):
            assert (run / name).is_file(), name
    assert cv2.imread(str(run / "fig9_trajectories.png")) is not None and (run / "fig10_scale.png").is_file()


@pytest.mark.slow  # ORB-SLAM3 on a TUM folder and a KITTI odometry tree at 320x240
@pytest.mark.parametrize("source", ["tum", "kitti_odometry"])
def test_tum_and_kitti_sequences_run_the_same_way(tmp_path, data_dir, vocabulary, source):
    needs_orbslam3()
    spec = WorldSpec(
        height=240, width=320, frames_per_scene=20, fps=30.0, scenes=(("test", 1),), gaze="objects"
    )
    s = render_scene(spec, "test", 0)
    if source == "tum":
        folder = tum_folder_of_scene(tmp_path / "tum", s)
        K = s["K"]
        extra = [f"sequence.root={tmp_path / 'tum'}", f"sequence.name={folder.name}"]
        extra.append(f"sequence.intrinsics=[{K[0, 0]},{K[1, 1]},{K[0, 2]},{K[1, 2]}]")
        keys = {"predicted", "gt_depth", "mono"}
    else:
        kitti_odometry_of_scene(tmp_path / "kitti", s)
        extra = [f"sequence.root={tmp_path / 'kitti'}", "sequence.name=05"]
        keys = {"predicted", "mono"}  # KITTI odometry has no depth
    report = slam(orb_cfg(tmp_path, data_dir, [f"sequence.source={source}", *extra]))
    assert set(report["runs"]) == keys and report["runs"]["predicted"]["posed"] > 0
    assert len(report["table4"]) == len(keys)
    if source == "kitti_odometry":
        assert (tmp_path / "run" / "traj_predicted_kitti.txt").is_file()


def test_camera_with_skew_stops_before_orbslam3_starts(tmp_path, data_dir):
    s = render_scene(WorldSpec(height=240, width=320, frames_per_scene=5, scenes=(("test", 1),)), "test", 0)
    kitti_odometry_of_scene(tmp_path / "kitti", s, skew=2.5)
    extra = ["sequence.source=kitti_odometry", f"sequence.root={tmp_path / 'kitti'}", "sequence.name=05"]
    with pytest.raises(
        CreamError, match="sequence kitti_05: a camera ORB-SLAM3 cannot take: its K has skew 2.5"
    ):
        slam(orb_cfg(tmp_path, data_dir, extra))


@pytest.mark.slow  # slam.py in a child process, as a user runs it
def test_bad_input_on_the_command_line_is_one_line_and_exit_2(tmp_path, data_dir):
    needs_orbslam3()
    cases = {
        "slam.vocabulary=/nowhere/ORBvoc.txt": "slam.vocabulary: no vocabulary file at /nowhere/ORBvoc.txt",
        "sequence.frames=2": "has 2 frame(s): ORB-SLAM3 needs at least 3",
        "slam.orb.features=300": "slam.orb.features=300: ORB-SLAM3 keeps at most that many keypoints",
    }
    for override, message in cases.items():
        proc = run_cli(["slam.py", "slam.backend=orbslam3", *VGA_THIRD, override], tmp_path, data_dir)
        assert proc.returncode == 2, proc.stderr[-2000:]
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], proc.stderr

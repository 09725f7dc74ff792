"""predict.py's pipeline (cream.runtime.stream): the same depth in the same order as the synchronous path
for a video, a folder and a bag; frames in order under a network whose frames finish out of order; a live
source that drops frames and counts them; a failing stage that is one line, exit 2, leaves no output and no
thread behind."""

from __future__ import annotations

import importlib.util
import json
import random
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext

import cv2
import numpy as np
import pytest

import cream.runtime.bag_writer
import cream.runtime.frame_io
from cream.errors import CreamError, exit_on_error
from cream.runtime.backends import Pending
from cream.runtime.stream import THREADS, run_frames
from cream.runtime.timing import summary
from cream.settings.deploy import predict_settings
from cream.tasks.predict import predict
from helpers.bags import bag_path, read_back, tiny_scene, write_bag
from helpers.cli import run_cli
from helpers.config import compose_cfg


def _frames(n: int, at=None):
    rng = np.random.default_rng(0)
    for i in range(n):
        yield rng.integers(0, 255, (6, 8, 3), dtype=np.uint8), i, None if at is None else at(i)


def _depth(rgb: np.ndarray, *, at_network: bool = False) -> np.ndarray:
    return rgb.mean(axis=2).astype(np.float32)


def _no_stage_left() -> bool:
    return not [t for t in threading.enumerate() if t.name in THREADS]


class Recorder:
    """A sink that keeps (seq, meta, depth) of every frame and whether its block ended cleanly."""

    def __init__(self) -> None:
        self.frames: list[tuple[int, object, np.ndarray]] = []
        self.closed_with: list[object] = []

    @contextmanager
    def __call__(self):
        try:
            yield lambda f: self.frames.append((f.seq, f.meta, f.depth))
        except BaseException as err:
            self.closed_with.append(type(err))
            raise
        else:
            self.closed_with.append(None)


# ----- the engine ------------------------------------------------------------------------------------------
class OutOfOrder:
    """A network with 3 frames in flight that finish in random order after random delays."""

    def __init__(self) -> None:
        self.pool, self.rng = ThreadPoolExecutor(3), random.Random(0)

    def __call__(self, rgb, *, at_network=False):
        return _depth(rgb)

    def frames_in_flight(self, h: int, w: int) -> int:
        return 3

    def start(self, rgb, *, at_network=False) -> Pending:
        delay = self.rng.uniform(0.0, 0.01)
        job = self.pool.submit(lambda: (time.sleep(delay), _depth(rgb))[1])
        return Pending(job.result, job.done)


@pytest.mark.parametrize("pipeline", [True, False])
def test_the_writer_sees_every_frame_in_order_when_the_network_finishes_them_out_of_order(pipeline):
    net, sink = OutOfOrder(), Recorder()
    report = run_frames(frames=_frames(40), predictor=net, sink=sink, pipeline=pipeline)
    net.pool.shutdown()
    assert [seq for seq, _, _ in sink.frames] == list(range(40)) == [m for _, m, _ in sink.frames]
    for _, _, depth in sink.frames:
        assert depth.shape == (6, 8)
    want = [_depth(rgb) for rgb, _, _ in _frames(40)]
    assert all(np.array_equal(a, b[2]) for a, b in zip(want, sink.frames, strict=True))
    assert report["frames"] == 40 and report["dropped"] == 0 and report["in_flight"] == (3 if pipeline else 1)
    assert report["end_to_end_fps"] > 0 and report["network_fps"] > 0
    assert 0 <= report["latency_ms"]["p50"] <= report["latency_ms"]["p99"] <= report["latency_ms"]["max"]
    assert set(report["ms_per_frame"]) == {"decode", "network", "write"} and sink.closed_with == [None]
    assert "40 frames" in summary(report) and "0 dropped" in summary(report)
    assert _no_stage_left()


def test_a_plain_network_slowed_at_random_keeps_the_order():
    rng = random.Random(1)

    def slow(rgb, *, at_network=False):
        time.sleep(rng.uniform(0.0, 0.005))
        return _depth(rgb)

    sink = Recorder()
    run_frames(frames=_frames(30), predictor=slow, sink=sink, queue_size=2)
    assert [seq for seq, _, _ in sink.frames] == list(range(30))


def test_a_live_source_drops_the_oldest_waiting_frame_and_counts_it_a_file_never_drops():
    def slow(rgb, *, at_network=False):
        time.sleep(0.02)
        return _depth(rgb)

    sink = Recorder()  # a 200 fps recording played at its own rate through a 50 fps network
    report = run_frames(frames=_frames(40, at=lambda i: i / 200), predictor=slow, sink=sink, realtime=True)
    seqs = [seq for seq, _, _ in sink.frames]
    assert (
        report["dropped"] > 0 and report["frames"] + report["dropped"] == 40 == len(seqs) + report["dropped"]
    )
    assert seqs == sorted(set(seqs)) and seqs[0] == 0 and seqs[-1] == 39  # the newest frame is never dropped
    assert f"{report['dropped']} dropped" in summary(report)
    sink = Recorder()  # a camera (no recording times): as fast as it reads
    report = run_frames(frames=_frames(20), predictor=slow, sink=sink, realtime=True)
    assert report["dropped"] > 0 and report["frames"] + report["dropped"] == 20
    sink = Recorder()
    report = run_frames(frames=_frames(20, at=lambda i: i / 200), predictor=slow, sink=sink, realtime=False)
    assert report["dropped"] == 0 and [s for s, _, _ in sink.frames] == list(range(20))
    assert _no_stage_left()


@pytest.mark.parametrize("where", ["reader", "network", "writer"])
def test_a_failing_stage_stops_the_others_and_is_raised_as_it_was(where):
    error = CreamError(f"the {where} failed")

    def frames():
        for item in _frames(50):
            if where == "reader" and item[1] == 5:
                raise error
            yield item

    def net(rgb, *, at_network=False):
        if where == "network" and net.calls == 5:
            raise error
        net.calls += 1
        return _depth(rgb)

    net.calls = 0
    seen: list[int] = []

    def write(frame):
        if where == "writer" and frame.seq == 5:
            raise error
        seen.append(frame.seq)

    sink = Recorder()

    @contextmanager
    def failing_sink():
        with sink():
            yield write

    with pytest.raises(CreamError) as raised:
        run_frames(frames=frames(), predictor=net, sink=failing_sink)
    assert raised.value is error and seen == list(range(len(seen))) and len(seen) <= 5
    assert sink.closed_with and sink.closed_with[0] is not None  # the sink's block ended with an exception
    assert _no_stage_left()


def test_realtime_needs_the_pipeline():
    with pytest.raises(ValueError, match="realtime needs the pipeline"):
        run_frames(
            frames=_frames(1),
            predictor=_depth,
            sink=lambda: nullcontext(print),
            pipeline=False,
            realtime=True,
        )


# ----- predict.py: the pipelined run against the synchronous one -------------------------------------------
def _video(path, n: int = 6) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (64, 48))
    rng = np.random.default_rng(1)
    for _ in range(n):
        writer.write(cv2.resize(rng.integers(0, 255, (6, 8, 3), dtype=np.uint8), (64, 48)))
    writer.release()


def _run(args: list[str], tmp_path, data_dir) -> dict:
    return predict(compose_cfg(args, tmp_path, data_dir, name="predict"))


@pytest.mark.slow  # a network per run, twice
def test_a_pipelined_video_gives_the_same_depth_in_the_same_order(tmp_path, data_dir, monkeypatch):
    video = tmp_path / "in.mp4"
    _video(video)
    depths: dict[bool, list[np.ndarray]] = {True: [], False: []}
    side_by_side = cream.runtime.frame_io.side_by_side
    for pipeline in (False, True):

        def record(rgb, depth, jet_max, fps, into=depths[pipeline]):
            into.append(depth.copy())
            return side_by_side(rgb, depth, jet_max, fps)

        monkeypatch.setattr(cream.runtime.frame_io, "side_by_side", record)
        out = tmp_path / f"out_{pipeline}"
        info = _run(
            [f"input={video}", f"output={out}", f"pipeline={str(pipeline).lower()}"], tmp_path, data_dir
        )
        assert info["frames"] == 6 and info["dropped"] == 0 and info["pipeline"] is pipeline
        report = json.loads((out / "predict.json").read_text())
        assert report["realtime"] is False and report["latency_ms"]["p99"] >= report["latency_ms"]["p50"] > 0
        cap = cv2.VideoCapture(str(out / "depth.mp4"))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6 and not list(out.glob(".depth.partial*"))
    assert len(depths[True]) == 6 and all(
        np.array_equal(a, b) for a, b in zip(depths[False], depths[True], strict=True)
    )
    assert any(not np.array_equal(depths[True][0], d) for d in depths[True][1:])  # the frames differ


@pytest.mark.slow
def test_a_pipelined_folder_writes_the_same_files_in_the_same_order(tmp_path, data_dir, monkeypatch, capsys):
    src = tmp_path / "images"
    src.mkdir()
    rng = np.random.default_rng(2)
    for i in range(5):
        cv2.imwrite(
            str(src / f"im{i}.png"), cv2.resize(rng.integers(0, 255, (6, 8, 3), dtype=np.uint8), (64, 48))
        )
    order: dict[bool, list[str]] = {True: [], False: []}
    write = cream.runtime.frame_io.atomic_write_bytes
    for pipeline in (False, True):

        def record(path, data, into=order[pipeline]):
            into.append(path.name)
            return write(path, data)

        monkeypatch.setattr(cream.runtime.frame_io, "atomic_write_bytes", record)
        info = _run(
            [f"input={src}", f"output={tmp_path / str(pipeline)}", f"pipeline={pipeline}"], tmp_path, data_dir
        )
        assert info["images"] == info["frames"] == 5
        assert "5 frames, " + ("pipelined" if pipeline else "synchronous") in capsys.readouterr().out
    assert order[True] == order[False] == [f"im{i}_{k}.png" for i in range(5) for k in ("depth", "jet")]
    for name in order[True]:
        assert (tmp_path / "True" / name).read_bytes() == (tmp_path / "False" / name).read_bytes()


@pytest.mark.slow
def test_a_pipelined_bag_gives_the_same_depth_and_stamps_sqlite3_in_and_out(tmp_path, data_dir):
    """An sqlite3 bag is read and written on the pipeline's threads (sqlite3 keeps to the thread that
    opened it)."""
    scene = tiny_scene(frames=5, size=(48, 64))
    path = bag_path(tmp_path, "sqlite3")
    stamps = write_bag(path, scene, storage="sqlite3", depth=None)
    got = {}
    for pipeline in (False, True):
        target = tmp_path / f"depth_{pipeline}"  # a ROS 2 sqlite3 folder
        info = _run([f"input={path}", f"output={target}", f"pipeline={pipeline}"], tmp_path, data_dir)
        assert info["frames"] == 5 and info["pipeline"] is pipeline
        got[pipeline] = [(m[1], bytes(m[3].data)) for m in read_back(target) if m[0] == "/cream/depth"]
        assert [stamp for stamp, _ in got[pipeline]] == stamps
    assert got[True] == got[False]


@pytest.mark.slow
def test_a_writer_that_fails_is_one_line_exit_2_and_leaves_no_video(tmp_path, data_dir, monkeypatch, capsys):
    video = tmp_path / "in.mp4"
    _video(video)
    side_by_side, calls = cream.runtime.frame_io.side_by_side, []

    def full_disk(*args):
        calls.append(1)
        if len(calls) == 3:
            raise CreamError("cannot write the third frame")
        return side_by_side(*args)

    monkeypatch.setattr(cream.runtime.frame_io, "side_by_side", full_disk)
    out = tmp_path / "out"
    cfg = compose_cfg([f"input={video}", f"output={out}"], tmp_path, data_dir, name="predict")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    lines = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and lines == ["error: cannot write the third frame"]
    assert (
        not (out / "depth.mp4").exists()
        and not list(out.glob(".depth*"))
        and not (out / "predict.json").exists()
    )
    assert _no_stage_left()


@pytest.mark.slow
def test_a_reader_that_fails_mid_bag_is_one_line_and_leaves_no_bag(tmp_path, data_dir, monkeypatch, capsys):
    scene = tiny_scene(frames=4, size=(48, 64))
    path = bag_path(tmp_path, "ros1")
    write_bag(path, scene, storage="ros1", depth=None)
    colour_frames = cream.runtime.bag_writer.colour_frames

    def truncated(*args, **kwargs):
        for i, item in enumerate(colour_frames(*args, **kwargs)):
            if i == 2:
                raise CreamError(f"cannot read bag {path}: truncated")
            yield item

    monkeypatch.setattr(cream.runtime.bag_writer, "colour_frames", truncated)
    target = tmp_path / "out" / "depth.mcap"
    target.parent.mkdir()
    cfg = compose_cfg([f"input={path}", f"output={target}"], tmp_path, data_dir, name="predict")
    with pytest.raises(SystemExit) as stop:
        exit_on_error(predict)(cfg)
    lines = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and lines == [f"error: cannot read bag {path}: truncated"]
    assert list(target.parent.iterdir()) == []  # no bag, no partial folder
    assert _no_stage_left()


# ----- the keys --------------------------------------------------------------------------------------------
def test_realtime_is_on_for_a_camera_and_off_for_a_file_unless_given(tmp_path, data_dir):
    def settings(*args):
        return predict_settings(compose_cfg(list(args), tmp_path, data_dir, name="predict"))

    assert settings("input=0").realtime and settings("input=0").pipeline
    assert not settings("input=clip.mp4").realtime and settings("input=clip.mp4", "realtime=true").realtime
    assert not settings("input=0", "pipeline=false").realtime
    for args, needle in (
        (("input=0", "pipeline=1"), "pipeline must be true or false, got 1"),
        (
            ("input=0", "realtime=yes"),
            "realtime must be true, false or null (null: on for a camera), got 'yes'",
        ),
        (("input=0", "realtime=true", "pipeline=false"), "realtime=true drops the frames the network cannot"),
    ):
        with pytest.raises(CreamError) as err:
            settings(*args)
        assert str(err.value).startswith(needle) and "\n" not in str(err.value)


def test_realtime_on_a_folder_is_one_line(tmp_path, data_dir):
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(
        CreamError, match=r"^realtime=true plays a camera, a video or a bag at its own rate; image"
    ):
        _run([f"input={tmp_path / 'a.png'}", "realtime=true"], tmp_path, data_dir)


# ----- the int8 stream backend's frames in flight ----------------------------------------------------------
@pytest.mark.slow  # a child process per run (OpenVINO's threads), int8 on a trained run
@pytest.mark.skipif(importlib.util.find_spec("openvino") is None, reason="OpenVINO (optional) not installed")
def test_the_int8_stream_backend_in_flight_gives_the_synchronous_depth(runs, tmp_path, data_dir):
    scene = tiny_scene(frames=6, size=(48, 64))
    path = bag_path(tmp_path, "ros1")
    write_bag(path, scene, storage="ros1", depth=None)
    ckpt = next((runs["r"] / "checkpoints").glob("best-*.ckpt"))
    got = {}
    for pipeline in ("false", "true"):
        target = tmp_path / f"depth_{pipeline}.mcap"
        args = [f"ckpt={ckpt}", f"input={path}", f"output={target}", f"pipeline={pipeline}"]
        args.append("backend=openvino_int8_avx2_stream")
        proc = run_cli(["predict.py", *args], tmp_path, data_dir)
        assert proc.returncode == 0, proc.stderr[-2000:]
        got[pipeline] = [(m[1], bytes(m[3].data)) for m in read_back(target) if m[0] == "/cream/depth"]
        assert len(got[pipeline]) == 6
        if pipeline == "true":
            assert "in flight" in proc.stdout, proc.stdout[-2000:]
    assert got["true"] == got["false"]

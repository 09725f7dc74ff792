"""Hardening III (issue 37), the file side: FIFOs and devices are never read (item 9), decoded images are
capped by dataset.max_image_pixels (item 11), the teacher cache is keyed by its frames' files (item 6), a
waiting student takes a dead holder's teacher lock over (item 8), an unwritable teacher folder is found before
training and a failed run says so in run.json (item 7), and a broken transformers folder is one line.

Every FIFO case runs in a forked child with a deadline: a regression fails the test instead of hanging it.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import multiprocessing
import os
import socket
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from torch import nn
from torch.utils.data import Dataset

from cream import locks, runs
from cream.data.datamodule import collate
from cream.data.readers import DEFAULT_MAX_PIXELS, read_depth, read_rgb, text_lines
from cream.data.unlabelled import TrainingFrames, read_unlabelled
from cream.errors import CreamError, exit_on_error
from cream.io import file_hash, file_stamps, hash_files, safe_load
from cream.settings.training import teacher_settings
from cream.transfer import teacher_cache, teacher_supply
from helpers.config import CONF
from helpers.data import write_png

FIFO = "is not a regular file (a FIFO)"


def guarded(fn, *args, deadline: float = 60.0) -> str:
    """fn(*args) in a forked child: the one-line message of the CreamError it raised ("" if none); a child
    still running at the deadline (a reader blocked on a FIFO) is killed and fails the test."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def run() -> None:
        try:
            fn(*args)
            child.send("")
        except CreamError as err:
            child.send(str(err))
        except BaseException as err:  # noqa: BLE001 (reported to the test, which fails on it)
            child.send(f"not a CreamError: {type(err).__name__}: {err}")

    proc = ctx.Process(target=run, daemon=True)
    proc.start()
    proc.join(deadline)
    if proc.is_alive():
        proc.kill()
        proc.join()
        pytest.fail(f"{getattr(fn, '__name__', fn)} still blocked after {deadline:g} s (a FIFO was read)")
    assert parent.poll(5), f"the child exited ({proc.exitcode}) without an answer"
    message = parent.recv()
    assert not message.startswith("not a CreamError"), message
    assert "\n" not in message and "Traceback" not in message
    return message


def fifo(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    os.mkfifo(path)
    return path


# ----- item 9: FIFOs and devices --------------------------------------------------------------------------
def test_a_fifo_named_as_a_video_for_dataset_unlabelled_is_one_line(tmp_path):
    clip = fifo(tmp_path / "clip.mp4")
    message = guarded(read_unlabelled, clip, 16, 24)
    assert message.startswith(f"dataset.unlabelled={clip} {FIFO}: replace it with a regular file")


def test_a_fifo_among_the_unlabelled_images_is_named(tmp_path):
    write_png(tmp_path / "frames" / "a.png", np.zeros((8, 8, 3), np.uint8))
    bad = fifo(tmp_path / "frames" / "b.png")
    message = guarded(read_unlabelled, tmp_path / "frames", 16, 24)
    assert message.startswith(f"dataset.unlabelled: {bad} {FIFO}")


@pytest.mark.parametrize("reader", ["read_rgb", "read_depth", "hash_files", "file_hash", "safe_load", "list"])
def test_every_reader_refuses_a_fifo_in_one_line(tmp_path, reader):
    path = fifo(tmp_path / ("x.txt" if reader == "list" else "x.png"))
    call = {
        "read_rgb": lambda: read_rgb(path),
        "read_depth": lambda: read_depth(path, 1000.0),
        "hash_files": lambda: hash_files([path]),
        "file_hash": lambda: file_hash(path),
        "safe_load": lambda: safe_load(path),
        "list": lambda: list(text_lines(path)),
    }[reader]
    assert FIFO in guarded(call) and str(path) in guarded(call)


@pytest.mark.parametrize("planted", ["fifo", "dev-zero link"])
def test_a_transformers_folder_with_a_fifo_or_a_device_link_is_one_line(tmp_path, planted):
    from cream.models.pretrained import hf_teacher, source_hash

    folder = tmp_path / "hf"
    folder.mkdir()
    (folder / "config.json").write_text('{"model_type": "glpn"}')
    if planted == "fifo":
        bad, kind = fifo(folder / "model.safetensors"), "a FIFO"
    else:
        bad, kind = folder / "extra.bin", "a character device, through a link to /dev/zero"
        bad.symlink_to("/dev/zero")
    message = guarded(hf_teacher, str(folder))
    assert message.startswith(f"teacher.path {bad} is not a regular file ({kind}): replace it")
    assert f"{bad} is not a regular file ({kind})" in guarded(source_hash, folder)  # the hash reads none


def test_a_fifo_is_exit_2_and_one_line_on_stderr(tmp_path):
    clip = fifo(tmp_path / "clip.mp4")

    def command() -> None:  # what an entry script does with the CreamError
        stderr = io.StringIO()
        with contextlib.redirect_stderr(stderr):
            try:
                exit_on_error(read_unlabelled)(clip, 16, 24)
            except SystemExit as stop:
                raise CreamError(f"exit {stop.code} | {stderr.getvalue().rstrip()}") from None

    said = guarded(command)
    assert said.startswith(f"exit 2 | error: dataset.unlabelled={clip} {FIFO}")


# ----- item 11: dataset.max_image_pixels -------------------------------------------------------------------
def huge_png(path: Path, width: int = 20000, height: int = 20000) -> Path:
    """A small PNG whose header declares width x height (its pixels are never decoded by cream)."""
    data = bytearray(cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes())
    data[16:24] = width.to_bytes(4, "big") + height.to_bytes(4, "big")  # IHDR: after 8 + 4 + 4 bytes
    data[29:33] = zlib.crc32(bytes(data[12:29])).to_bytes(4, "big")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(data))
    return path


def huge_jpeg(path: Path, width: int = 20000, height: int = 20000) -> Path:
    data = bytearray(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    sof = data.index(b"\xff\xc0")  # baseline SOF0: length(2) precision(1) height(2) width(2)
    data[sof + 5 : sof + 9] = height.to_bytes(2, "big") + width.to_bytes(2, "big")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(data))
    return path


@pytest.fixture
def no_decoding(monkeypatch):
    """cv2.imdecode fails the test: a refused image must be refused from its header."""

    def decode(*args, **kwargs):
        raise AssertionError("decoded")

    monkeypatch.setattr(cv2, "imdecode", decode)


@pytest.mark.parametrize("make", [huge_png, huge_jpeg], ids=["png", "jpeg"])
def test_a_huge_unlabelled_image_is_refused_before_decoding(tmp_path, make, no_decoding):
    path = make(tmp_path / "frames" / ("big.png" if make is huge_png else "big.jpg"))
    assert path.stat().st_size < 2000
    with pytest.raises(CreamError) as err:
        read_unlabelled(tmp_path / "frames", 16, 24, max_pixels=DEFAULT_MAX_PIXELS)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"dataset.unlabelled: {path} is 20000x20000 pixels (400.0 MP")
    assert f"more than dataset.max_image_pixels={DEFAULT_MAX_PIXELS}: downscale it, or raise" in msg


def test_the_cap_applies_to_a_labelled_dataset_s_images_and_depth_maps(tmp_path, no_decoding):
    from cream.data.folder import FolderSource
    from cream.data.real import Record

    cfg = {"root": str(tmp_path), "invalid_value": 0.0, "depth_scale": 1000.0, "intrinsics": None}
    rgb, depth = huge_png(tmp_path / "rgb" / "a.png"), huge_png(tmp_path / "depth" / "a.png", 9000, 9000)
    source = FolderSource({**cfg, "max_image_pixels": 1_000_000})
    with pytest.raises(CreamError, match=rf"^{rgb} is 20000x20000 pixels .*dataset.max_image_pixels=1000000"):
        source.load(Record(str(rgb), str(rgb), str(depth)))
    with pytest.raises(CreamError, match=rf"^{depth} is 9000x9000 pixels"):
        read_depth(depth, 1000.0, max_pixels=1_000_000)
    source = FolderSource(cfg)  # a config without the key: the default cap
    with pytest.raises(CreamError, match=f"max_image_pixels={DEFAULT_MAX_PIXELS}"):
        source.load(Record(str(rgb), str(rgb), str(depth)))


def test_a_video_s_frame_size_is_checked_before_its_frames_are_decoded(tmp_path):
    path = tmp_path / "robot.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
    for i in range(3):
        writer.write(np.full((24, 32, 3), 30 * i, np.uint8))
    writer.release()
    with pytest.raises(CreamError) as err:
        read_unlabelled(path, 24, 32, max_pixels=500)
    assert str(err.value) == (
        f"dataset.unlabelled={path} is 32x24 pixels a frame (0.0 MP decoded), more than "
        "dataset.max_image_pixels=500: downscale it, or raise dataset.max_image_pixels (memory: about 3 "
        "bytes a pixel)"
    )
    assert read_unlabelled(path, 24, 32, max_pixels=None).shape == (3, 24, 32, 3)  # null: no cap


def test_every_dataset_config_sets_the_cap_and_bad_values_are_one_line():
    from cream.settings.ranges import check_dataset_values

    for path in sorted((CONF / "dataset").glob("*.yaml")):
        line = [x for x in path.read_text().splitlines() if x.startswith("max_image_pixels:")]
        assert line and line[0].startswith("max_image_pixels: 50000000 # "), path
    base = {"height": 8, "width": 8}
    check_dataset_values(OmegaConf.create({**base, "max_image_pixels": None}))
    for bad in (0, -5, "abc", 1.5):
        with pytest.raises(CreamError, match=r"^dataset.max_image_pixels must be an integer >= 1, got"):
            check_dataset_values(OmegaConf.create({**base, "max_image_pixels": bad}))


# ----- item 6: the teacher cache is keyed by its frames --------------------------------------------------
class MeanTeacher(nn.Module):
    """features: the image's mean colour in each of 64 channels (a frame's own value, so a stale cache
    shows)."""

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return x.mean(1, keepdim=True).expand(-1, 64, -1, -1)


class Plain(Dataset):
    def __len__(self) -> int:
        return 2

    def __getitem__(self, i: int) -> dict:
        return {"image": torch.zeros(3, 8, 8), "depth": torch.ones(1, 8, 8), "valid": torch.ones(1, 8, 8) > 0}


def _frames(folder: Path, cfg: dict) -> TrainingFrames:
    extra = read_unlabelled(folder, 8, 8, int(cfg["unlabelled_step"]))
    return TrainingFrames(Plain(), labelled=2, extra=extra)


@pytest.fixture
def cache_case(tmp_path):
    folder = tmp_path / "unlabelled"
    for i in range(3):
        write_png(folder / f"{i}.png", np.full((8, 8, 3), 50 * i, np.uint8))
    (tmp_path / "teacher.pt").write_bytes(b"a teacher")
    cfg = {"name": "synthetic", "height": 8, "width": 8, "unlabelled": str(folder), "unlabelled_step": 1}

    def build():
        return teacher_cache.teacher_tensors(
            MeanTeacher(), tmp_path / "teacher.pt", cfg, _frames(folder, cfg), tmp_path / "cache", 2, collate
        )

    return folder, build


def warnings_of(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


def test_replacing_an_unlabelled_image_rebuilds_the_cache_with_one_warning(cache_case, caplog):
    folder, build = cache_case
    first = build()
    assert float(first.array[2 + 1].max()) == pytest.approx(50 / 255, abs=1e-3)
    with caplog.at_level(logging.INFO, logger="cream.transfer.teacher_cache"):
        again = build()
    assert not warnings_of(caplog) and any("from the cache" in m for m in caplog.messages)
    assert again.path == first.path
    caplog.clear()
    write_png(folder / "1.png", np.full((8, 8, 3), 200, np.uint8))  # the same name, new pixels
    st = (folder / "1.png").stat()
    os.utime(folder / "1.png", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # whatever the clock's grain
    with caplog.at_level(logging.WARNING, logger="cream.transfer.teacher_cache"):
        rebuilt = build()
    (line,) = warnings_of(caplog)
    assert line == (
        f"teacher cache {first.path} is not usable (the frame files changed since it was built (1 changed: "
        f"{folder / '1.png'})): rebuilding it"
    )
    assert float(rebuilt.array[2 + 1].max()) == pytest.approx(200 / 255, abs=1e-3)  # the new image's


def test_an_added_or_removed_frame_is_named(cache_case, caplog):
    folder, build = cache_case
    path = build().path
    write_png(folder / "3.png", np.zeros((8, 8, 3), np.uint8))
    (folder / "0.png").unlink()
    with caplog.at_level(logging.WARNING, logger="cream.transfer.teacher_cache"):
        build()
    (line,) = warnings_of(caplog)
    assert f"(1 added: {folder / '3.png'}; 1 removed: {folder / '0.png'})" in line and str(path) in line


def test_a_cache_from_before_the_frame_stamps_is_rebuilt(cache_case, caplog):
    _, build = cache_case
    path = build().path
    record = json.loads(path.with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps({"key": record["key"]}))  # as an older cream wrote it
    with caplog.at_level(logging.WARNING, logger="cream.transfer.teacher_cache"):
        build()
    (line,) = warnings_of(caplog)
    assert "records no stamp of the frame files it was built from" in line


def test_the_stamps_of_thousands_of_frames_read_no_file(tmp_path, monkeypatch):
    folder = tmp_path / "many"
    folder.mkdir()
    for i in range(3000):
        (folder / f"{i:05d}.png").write_bytes(b"x" * (i % 7))
    paths = sorted(folder.iterdir())

    def refuse(*args, **kwargs):
        raise AssertionError("a file was opened")

    monkeypatch.setattr("builtins.open", refuse)
    monkeypatch.setattr(os, "open", refuse)
    started = time.perf_counter()
    stamps = file_stamps(paths, root=tmp_path)
    assert time.perf_counter() - started < 2.0
    monkeypatch.undo()
    assert stamps[8] == ("many/00008.png", 1, (folder / "00008.png").stat().st_mtime_ns)


def test_a_real_dataset_s_frames_are_its_images_and_containers(tmp_path):
    from cream.data.real import FrameDataset, Record, Source

    cfg = {"height": 8, "width": 8, "min_depth": 0.1, "max_depth": 10.0, "hflip": False}
    records = [Record("a.png", "rgb/a.png", "d/a.png"), Record(f"{tmp_path}/x.mat[3]", 3, 3)]
    records.append(Record(f"{tmp_path}/x.mat[4]", 4, 4))
    data = FrameDataset(Source({**cfg, "augment": {"enabled": False}}), records, train=True)
    assert teacher_cache.frame_files(data, {}) == ["rgb/a.png", f"{tmp_path}/x.mat"]
    assert teacher_cache.frame_files(TrainingFrames(data, labelled=1, extra=None), {}) == [
        "rgb/a.png",
        f"{tmp_path}/x.mat",
    ]


# ----- item 8: the pool teacher's lock --------------------------------------------------------------------
def pool_cfg(tmp_path: Path, wait_min: float = 1.0):
    return OmegaConf.create(
        {
            "teacher": {
                "checkpoint": str(tmp_path / "teachers" / "pool.pt"),
                "wait_min": wait_min,
                "pool": {"epochs": 1, "seed": 0, "dataset": {}},
            },
            "dataset": {"name": "synthetic"},
            "paths": {"output_dir": str(tmp_path / "run")},
            "seed": 0,
            "resume": None,
        }
    )


@pytest.fixture
def fast_polls(monkeypatch):
    monkeypatch.setattr(teacher_supply, "POLL_S", 0.05)
    monkeypatch.setattr(locks, "LOCK_GRACE_S", 0.5)


@pytest.fixture
def holder():
    """A live process (on this host) to stand for the teacher's trainer, and its lock record."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    time.sleep(0.05)
    stat = locks._proc_stat(proc.pid)
    yield proc, {"pid": proc.pid, "host": socket.gethostname(), "proc_start": stat[1] if stat else None}
    proc.kill()
    proc.wait()


def trainer_of(path: Path, calls: list):
    def train(run) -> dict:  # a TeacherRun: how the pool teacher's run differs from the student's
        assert run.regime["name"] == "teacher"
        calls.append(run)
        path.write_bytes(b"teacher weights")
        return {}

    return train


def test_a_waiting_student_takes_the_lock_of_a_holder_killed_while_it_waits(tmp_path, fast_polls, holder):
    proc, record = holder
    cfg = pool_cfg(tmp_path)
    path = Path(cfg.teacher.checkpoint)
    path.parent.mkdir(parents=True)
    lock = path.with_name(path.name + ".training")
    lock.write_text(json.dumps(record))
    threading.Timer(0.4, proc.kill).start()  # SIGKILL: the holder never removes its lock
    calls: list = []
    started = time.time()
    teacher_supply.ensure_pool_teacher(teacher_settings(cfg), trainer_of(path, calls))
    assert time.time() - started < 20 and len(calls) == 1 and path.is_file()  # not teacher.wait_min (60 s)
    assert not lock.exists()


@pytest.mark.parametrize("content", ["", "{not json"], ids=["empty", "unparsable"])
def test_an_empty_or_unparsable_lock_is_stale_after_its_grace(tmp_path, fast_polls, content, caplog):
    cfg = pool_cfg(tmp_path)
    path = Path(cfg.teacher.checkpoint)
    path.parent.mkdir(parents=True)
    lock = path.with_name(path.name + ".training")
    lock.write_text(content)  # a holder killed between creating and writing it
    calls: list = []
    with caplog.at_level(logging.WARNING, logger="cream.locks"):
        teacher_supply.ensure_pool_teacher(teacher_settings(cfg), trainer_of(path, calls))
    assert len(calls) == 1 and not lock.exists()
    assert warnings_of(caplog) == [f"{lock}: empty or unreadable (its holder died): taking it over"]


def test_a_live_holder_keeps_the_lock_until_wait_min(tmp_path, fast_polls, holder):
    _, record = holder
    cfg = pool_cfg(tmp_path, wait_min=0.01)
    path = Path(cfg.teacher.checkpoint)
    path.parent.mkdir(parents=True)
    lock = path.with_name(path.name + ".training")
    lock.write_text(json.dumps(record))
    calls: list = []
    with pytest.raises(CreamError) as err:
        teacher_supply.ensure_pool_teacher(teacher_settings(cfg), trainer_of(path, calls))
    assert not calls and lock.is_file()
    assert str(err.value).startswith(
        f"the teacher {path} is being trained by another process (pid {record['pid']} on {record['host']}, "
    )


def test_another_host_s_lock_is_judged_by_its_heartbeat(tmp_path, fast_polls, monkeypatch):
    monkeypatch.setattr(teacher_supply, "LOCK_STALE_S", 5.0)
    lock = tmp_path / "t.pt.training"
    lock.write_text(json.dumps({"pid": 1, "host": "another-host", "proc_start": 1}))
    assert not teacher_supply._take_lock(lock)  # fresh: it may be alive over there
    past = time.time() - 10
    os.utime(lock, (past, past))  # no heartbeat for 10 s
    assert teacher_supply._take_lock(lock) and locks.holds(lock)
    with locks.heartbeat(lock, 0.05):  # what the holder's thread does while it trains
        os.utime(lock, (past, past))
        time.sleep(0.4)
    assert time.time() - lock.stat().st_mtime < 2


def test_a_holder_taken_over_leaves_the_new_holder_s_lock(tmp_path, fast_polls):
    cfg = pool_cfg(tmp_path)
    path = Path(cfg.teacher.checkpoint)
    lock = path.with_name(path.name + ".training")

    def train(run) -> dict:  # meanwhile another process judged this one gone and took the lock
        lock.write_text(json.dumps({"pid": 1, "host": "another-host"}))
        path.write_bytes(b"w")
        return {}

    teacher_supply.ensure_pool_teacher(teacher_settings(cfg), train)
    assert lock.is_file()


def test_a_resume_claim_that_is_empty_is_taken_over(tmp_path, fast_polls):
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    (run_dir / runs.LOCK_FILE).write_text("")
    past = time.time() - 5
    os.utime(run_dir / runs.LOCK_FILE, (past, past))
    lock = runs.claim(run_dir, tmp_path / "new")
    assert json.loads(lock.read_text())["pid"] == os.getpid()
    runs.release_claims(tmp_path / "new")


# ----- item 7: the teacher folder and run.json ------------------------------------------------------------
def test_an_unwritable_teacher_folder_is_found_before_the_pool_teacher_trains(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    cfg = pool_cfg(tmp_path)
    cfg.teacher.checkpoint = str(tmp_path / "file" / "teachers" / "pool.pt")
    calls: list = []
    with pytest.raises(CreamError) as err:
        teacher_supply.ensure_pool_teacher(
            teacher_settings(cfg), trainer_of(Path(cfg.teacher.checkpoint), calls)
        )
    assert not calls and "\n" not in str(err.value)
    assert str(err.value).startswith(f"cannot write into {tmp_path / 'file' / 'teachers'}: ")
    assert str(err.value).endswith("(set paths.teacher_dir=<a writable folder>)")


@pytest.mark.parametrize("regime, cached", [("teacher", False), ("t", True)])
def test_an_unwritable_teacher_folder_is_found_before_training(tmp_path, regime, cached):
    (tmp_path / "file").write_text("not a folder")
    teacher_dir = tmp_path / "file" / "teachers"
    cfg = OmegaConf.create(
        {
            "regime": {"name": regime},
            "teacher": {"checkpoint": str(teacher_dir / "small-seed42.pt")},
            "paths": {"teacher_dir": str(teacher_dir)},
        }
    )
    with pytest.raises(CreamError, match=r"^cannot write into .*\(set paths.teacher_dir"):
        teacher_supply.check_teacher_dirs(teacher_settings(cfg), cached)


def test_a_run_that_fails_is_marked_failed_in_run_json(tmp_path, monkeypatch):
    from cream.tasks import train as train_task

    out = tmp_path / "run"
    out.mkdir()

    def fails(cfg, opened) -> dict:
        runs.write_record(out, {"key": {"regime": "teacher"}, "started": 1.0}, status="running")
        raise CreamError("cannot write /x/teacher.pt: Permission denied (EACCES)")

    monkeypatch.setattr(train_task, "_train", fails)
    with pytest.raises(CreamError):
        train_task.train(OmegaConf.create({"paths": {"output_dir": str(out)}}))
    record = json.loads((out / runs.RUN_FILE).read_text())
    assert record["status"] == "failed" and record["error"].startswith("cannot write /x/teacher.pt")
    assert record["key"] == {"regime": "teacher"}


def test_another_process_s_running_record_is_left_alone(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    record = {"status": "running", "process": {"pid": os.getpid() + 1, "host": socket.gethostname()}}
    (out / runs.RUN_FILE).write_text(json.dumps(record))
    runs.mark_failed(out, RuntimeError("x"))
    assert json.loads((out / runs.RUN_FILE).read_text())["status"] == "running"
    runs.mark_failed(tmp_path / "none", RuntimeError("x"))  # no record yet: nothing to mark, no error


# ----- tracebacks: a transformers folder's own files ------------------------------------------------------
@pytest.mark.parametrize(
    "text, needle",
    [
        ("[1, 2]", "preprocessor_config.json holds a JSON list, not an object of preprocessing settings"),
        ('{"image_mean": "abc"}', "preprocessor_config.json key 'image_mean' is 'abc', expected 3 finite"),
        (
            '{"image_std": [0, 1, 1]}',
            "preprocessor_config.json key 'image_std' is [0, 1, 1], expected 3 numbers > 0",
        ),
        ("{oops", "preprocessor_config.json is not readable JSON"),
    ],
    ids=["list", "mean-string", "std-zero", "not-json"],
)
def test_a_bad_preprocessor_config_is_one_line_naming_the_file_and_key(tmp_path, text, needle):
    from cream.models.hf_sources import read_preprocessor

    (tmp_path / "preprocessor_config.json").write_text(text)
    with pytest.raises(CreamError) as err:
        read_preprocessor(tmp_path, str(tmp_path), [0.5] * 3, [0.5] * 3)
    assert str(err.value).startswith(f"teacher.path {tmp_path}: {needle}") and "\n" not in str(err.value)
    (tmp_path / "preprocessor_config.json").write_text('{"image_mean": 0.5, "image_std": [0.2, 0.3, 0.4]}')
    assert read_preprocessor(tmp_path, "p", [0.1] * 3, [0.1] * 3) == ([0.5] * 3, [0.2, 0.3, 0.4])


def test_a_config_value_of_the_wrong_type_is_one_line_naming_the_key(tmp_path, capsys):
    pytest.importorskip("transformers")
    from cream.models.pretrained import hf_teacher

    (tmp_path / "config.json").write_text(json.dumps({"model_type": "glpn", "depths": "abc"}))
    with pytest.raises(SystemExit) as stop:
        exit_on_error(hf_teacher)(str(tmp_path))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(
        f"error: teacher.path {tmp_path}: transformers cannot take config.json key 'depths' ("
    )


# ----- through train.py ---------------------------------------------------------------------------------
def one_error_line(proc) -> str:
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr and lines[-1].startswith("error: "), proc.stderr[-3000:]
    return lines[-1]


@pytest.mark.slow
def test_train_py_with_a_fifo_as_dataset_unlabelled_is_exit_2(tmp_path, data_dir):
    from helpers.cli import run_cli

    clip = fifo(tmp_path / "clip.mp4")
    args = ["train.py", "debug=fast", "dataset.labelled_fraction=0.5", f"dataset.unlabelled={clip}"]
    line = one_error_line(run_cli(args, tmp_path, data_dir, timeout=120))
    assert line.startswith(f"error: dataset.unlabelled={clip} {FIFO}")


@pytest.mark.slow
def test_train_py_finds_an_unwritable_teacher_folder_before_training(tmp_path, data_dir):
    from helpers.cli import run_cli

    (tmp_path / "file").write_text("not a folder")
    args = ["train.py", "debug=fast", "regime=teacher", f"paths.teacher_dir={tmp_path / 'file'}"]
    line = one_error_line(run_cli(args, tmp_path, data_dir, timeout=120))
    assert line.startswith(f"error: cannot write into {tmp_path / 'file'}/synthetic/default: Not a directory")
    assert line.endswith("(set paths.teacher_dir=<a writable folder>)")
    assert not list(tmp_path.glob("**/checkpoints/*.ckpt")) and not list(tmp_path.glob("**/run.json"))

"""Training survives being killed (SIGKILL mid-epoch and during a save, then `resume=auto`), a run is never
continued twice at once, and what is written atomically gets the mode a plain write gives."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from cream.data.synthetic import WorldSpec, load_split
from cream.errors import CreamError
from cream.export.trtexec_log import _write as write_table
from cream.io import atomic_torch_save, atomic_write_bytes, atomic_write_json
from cream.locks import this_process
from cream.runs import LOCK_FILE, claim, release_claims, resolve_resume
from cream.runtime.checkpoint_io import AtomicCheckpointIO
from cream.runtime.teachers import save_teacher
from cream.settings.training import train_settings
from helpers.cli import run_cli
from helpers.config import ROOT

EPOCHS, STEPS_PER_EPOCH = 8, 6  # 24 training frames, batch 4
ARGS = [
    "debug=fast",
    f"regime.epochs={EPOCHS}",
    "checkpoint_every_n_steps=2",
    "dataset.height=96",
    "dataset.width=128",
    "dataset.scenes={train:4,val:1,test:1}",
    "dataset.batch_size=4",
    "optim.lr=1e-4",
]


def start(root: Path, data_dir: Path, args: list[str], wrapper: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "CREAM_ROOT": str(root), "WANDB_SILENT": "true"}
    script = [str(ROOT / "train.py")] if wrapper is None else ["-c", wrapper, str(ROOT / "train.py")]
    cmd = [sys.executable, *script, *args, f"paths.data_dir={data_dir}"]
    return subprocess.Popen(
        cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )


def wait_for(predicate, proc: subprocess.Popen, timeout: float = 300) -> None:
    """Poll until predicate() holds while proc runs; proc is killed if the wait fails."""
    end = time.time() + timeout
    try:
        while time.time() < end:
            if predicate():
                return
            assert proc.poll() is None, f"run ended before it could be killed: {proc.stderr.read()[-2000:]}"
            time.sleep(0.01)
        raise AssertionError("timed out waiting for the run")
    except BaseException:
        proc.kill()
        raise


def runs(root: Path) -> list[Path]:
    return sorted((root / "logs/train/runs").iterdir())


def step_of(ckpt: Path) -> int:
    return int(torch.load(ckpt, weights_only=True)["global_step"])


@pytest.mark.slow
def test_sigkill_mid_epoch_then_resume_auto(tmp_path, data_dir):
    proc = start(tmp_path, data_dir, ARGS)
    last = lambda: next(iter(tmp_path.glob("logs/train/runs/*/checkpoints/last.ckpt")), None)  # noqa: E731
    wait_for(lambda: last() is not None and step_of(last()) >= STEPS_PER_EPOCH + 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = step_of(last())
    assert killed_at < EPOCHS * STEPS_PER_EPOCH
    proc = run_cli(["train.py", *ARGS, "resume=auto"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-3000:]
    first, second = runs(tmp_path)
    result = json.loads((second / "metrics.json").read_text())
    assert result["resumed_from"]["checkpoint"].startswith(str(first))
    assert result["resumed_from"]["global_step"] == killed_at
    assert result["global_step"] == EPOCHS * STEPS_PER_EPOCH  # the same number of steps as an unbroken run
    assert [h["epoch"] for h in result["val_history"]] == list(range(EPOCHS))  # every epoch, each once
    assert json.loads((second / "run.json").read_text())["status"] == "finished"
    assert json.loads((first / "run.json").read_text())["status"] == "running"  # the killed one
    assert (first / "checkpoints/last.ckpt").is_file()  # the old checkpoints are kept
    assert not (first / "resume.lock").exists()  # the claim on it ended with the run that continued it


@pytest.mark.slow
def test_a_finished_run_is_not_resumed(tmp_path, data_dir):
    for _ in range(2):
        assert run_cli(["train.py", "debug=fast", "resume=auto"], tmp_path, data_dir).returncode == 0
    second = json.loads((runs(tmp_path)[1] / "metrics.json").read_text())
    assert second["resumed_from"] is None


SLOW_SAVE = """
import os, runpy, sys, time
import cream.io as io
calls, replace = [0], os.replace
def slow(src, dst, *a, **k):
    if str(dst).endswith(".ckpt"):
        calls[0] += 1
        if calls[0] == 3:  # the third checkpoint write: the file is complete in its temporary name
            open(os.environ["CREAM_FLAG"], "w").close()
            time.sleep(60)
    return replace(src, dst, *a, **k)
io.os.replace = slow
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@pytest.mark.slow
def test_sigkill_during_a_save_leaves_no_half_checkpoint(tmp_path, data_dir, monkeypatch):
    flag = tmp_path / "saving"
    monkeypatch.setenv("CREAM_FLAG", str(flag))
    proc = start(tmp_path, data_dir, ARGS, wrapper=SLOW_SAVE)
    wait_for(flag.exists, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    ckpts = list(tmp_path.glob("logs/train/runs/*/checkpoints/*.ckpt"))
    assert ckpts
    for ckpt in ckpts:  # every checkpoint under its final name is whole
        assert "state_dict" in torch.load(ckpt, weights_only=True)
    proc = run_cli(["train.py", *ARGS, "resume=auto"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (
        json.loads((runs(tmp_path)[1] / "metrics.json").read_text())["global_step"]
        == EPOCHS * STEPS_PER_EPOCH
    )


@pytest.mark.slow
def test_same_seed_same_metrics(tmp_path, data_dir):
    results = []
    for i in range(2):
        (tmp_path / str(i)).mkdir()
        proc = run_cli(["train.py", "debug=fast", "seed=7"], tmp_path / str(i), data_dir)
        assert proc.returncode == 0, proc.stderr[-2000:]
    for i in range(2):
        run = next((tmp_path / str(i) / "logs/train/runs").iterdir())
        results.append(json.loads((run / "metrics.json").read_text())["test"])
    assert results[0] == results[1]


# ------------------------------------------------------------------------------------ resume=auto claims
def fake_run(cfg, name: str = "2024-01-01_00-00-00-000000", **record) -> Path:
    """An unfinished run folder of cfg's experiment, as a killed run leaves it: run.json and a checkpoint."""
    run = Path(cfg.paths.log_dir) / cfg.task_name / "runs" / name
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints/last.ckpt").write_bytes(b"weights")
    rec = {
        "key": train_settings(cfg).key,
        "started": 1.0,
        "status": "running",
        "wandb_id": "abc123",
        **record,
    }
    (run / "run.json").write_text(json.dumps(rec))
    return run


def sleeper() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])


def lock_of(proc: subprocess.Popen, out: Path) -> str:
    start = int(Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    return json.dumps({**this_process(), "pid": proc.pid, "proc_start": start, "output_dir": str(out)})


def test_a_run_being_resumed_is_not_resumed_twice(make_cfg, tmp_path):
    cfg = make_cfg(["resume=auto"])
    old = fake_run(cfg)
    first, second = tmp_path / "logs/train/runs/a", tmp_path / "logs/train/runs/b"
    ckpt, record = resolve_resume(train_settings(cfg), first)
    assert ckpt == old / "checkpoints/last.ckpt" and record["wandb_id"] == "abc123"
    lock = json.loads((old / LOCK_FILE).read_text())
    assert lock["pid"] == os.getpid() and lock["output_dir"] == str(first)
    with pytest.raises(CreamError) as err:  # started together: the second must not continue the same run
        resolve_resume(train_settings(cfg), second)
    assert str(err.value) == (
        f"run {old} is being resumed by pid {os.getpid()} ({first}); "
        "wait for it or start fresh with resume=null"
    )
    release_claims(first)  # what the first does when it finishes (write_record status=finished) or exits
    assert not (old / LOCK_FILE).exists()
    assert resolve_resume(train_settings(cfg), second)[0] == ckpt
    release_claims(second)


def test_a_claim_by_a_live_process_holds_and_a_dead_ones_is_taken_over(make_cfg, tmp_path):
    cfg = make_cfg(["resume=auto"])
    old = fake_run(cfg)
    other = tmp_path / "logs/train/runs/other"
    child = sleeper()
    try:
        (old / LOCK_FILE).write_text(lock_of(child, other))
        with pytest.raises(
            CreamError, match=f"^run {old} is being resumed by pid {child.pid} \\({other}\\); wait"
        ):
            resolve_resume(train_settings(cfg), tmp_path / "mine")
    finally:
        child.kill()
        child.wait()
    # SIGKILLed claimant: its pid is dead, so the next resume=auto takes the run over
    ckpt, _ = resolve_resume(train_settings(cfg), tmp_path / "mine")
    assert ckpt == old / "checkpoints/last.ckpt"
    assert json.loads((old / LOCK_FILE).read_text())["pid"] == os.getpid()
    release_claims(tmp_path / "mine")
    # a pid reused by an unrelated process (another start time) does not hold the claim either
    child = sleeper()
    try:
        lock = json.loads(lock_of(child, other))
        (old / LOCK_FILE).write_text(json.dumps({**lock, "proc_start": lock["proc_start"] - 1}))
        assert resolve_resume(train_settings(cfg), tmp_path / "mine")[0] == ckpt
        release_claims(tmp_path / "mine")
    finally:
        child.kill()
        child.wait()


def test_a_live_run_is_not_resumed_under_it(make_cfg, tmp_path):
    cfg = make_cfg(["resume=auto"])
    old = fake_run(cfg, process=this_process())  # its run.json names a live process: it is still training
    with pytest.raises(CreamError, match=f"^run {old} is still running \\(pid {os.getpid()}\\): wait for it"):
        resolve_resume(train_settings(cfg), tmp_path / "mine")
    assert not (old / LOCK_FILE).exists()


def test_simultaneous_claims_exactly_one_wins(tmp_path):
    run = tmp_path / "old"
    run.mkdir()
    barrier, won, lost = threading.Barrier(8), [], []

    def go(i: int) -> None:
        barrier.wait()
        try:
            won.append(claim(run, tmp_path / f"new{i}"))
        except CreamError as err:
            lost.append(str(err))

    threads = [threading.Thread(target=go, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(won) == 1 and len(lost) == 7 and all("is being resumed by pid" in m for m in lost)
    assert sorted(p.name for p in run.iterdir()) == [LOCK_FILE]  # no temporary files left
    release_claims()
    assert not (run / LOCK_FILE).exists()


# ------------------------------------------------------------------------------------------ file modes
@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_get_the_mode_a_plain_write_gives(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        paths = [
            atomic_write_bytes(tmp_path / "a.bin", b"x"),
            atomic_write_json(tmp_path / "run.json", {"a": 1}),
            atomic_torch_save({"w": torch.zeros(1)}, tmp_path / "t.pt"),
            save_teacher(tmp_path / "teacher.pt", torch.nn.Linear(2, 2), {"name": "lin"}, {}),
        ]
        AtomicCheckpointIO().save_checkpoint({"state_dict": {}}, tmp_path / "last.ckpt")
        write_table(str(tmp_path / "table_v.md"), "| fps |\n")
        spec = WorldSpec(height=8, width=8, frames_per_scene=1, scenes=(("test", 1),))
        load_split(tmp_path / "cache", spec, "test")
        paths += [tmp_path / "last.ckpt", tmp_path / "table_v.md", *(tmp_path / "cache").glob("*/test.npz")]
        (tmp_path / "plain.txt").write_text("x")
        assert len(paths) == 7
        for path in [*paths, tmp_path / "plain.txt"]:
            assert stat.S_IMODE(path.stat().st_mode) == mode, path
        os.chmod(tmp_path / "a.bin", 0o640)  # an existing file keeps its mode, as with a plain write
        atomic_write_bytes(tmp_path / "a.bin", b"y")
        assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == 0o640
    finally:
        os.umask(old)

"""ORB-SLAM3 (the pyorbslam3 bindings) on a sequence written by write_orbslam_folder, in a child process.

Before ORB-SLAM3 starts, cream.pose.orbslam.check_input refuses, one line each, what would give a run of
invalid poses (too few frames, a camera its pinhole model cannot take, a feature budget or frame size whose
ORB keypoints cannot initialise). Each run then goes to cream/pose/orbslam3_worker.py in its own process: a
crash in ORB-SLAM3 (C++) ends that child only, and its progress file names the frame; the parent turns it
into one CreamError naming the sequence and the frame. The run's trajectory is ORB-SLAM3's own (all frames of
its largest map after local and global bundle adjustment, TUM format) and its per-frame tracking states say
where it initialised, lost track, relocalised or started a new map.
"""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cream.data.readers import text_lines
from cream.data.rigid import quat_to_matrix
from cream.errors import CreamError
from cream.io import atomic_write_bytes
from cream.pose.orbslam import SENSOR_NAMES
from cream.pose.trajectory import Trajectory

log = logging.getLogger(__name__)
WORKER = Path(__file__).with_name("orbslam3_worker.py")
INSTALL = "pip install -e '.[orbslam3]'"
TRACKED = ("OK", "OK_KLT")
LOST = ("RECENTLY_LOST", "LOST")


def pyorbslam3_version() -> str | None:
    """The installed pyorbslam3's version, or None where it does not import."""
    try:
        import pyorbslam3  # noqa: F401  (loads the C++ library, starts nothing)
    except ImportError:
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pyorbslam3")
    except PackageNotFoundError:
        return "unknown version"


# ---------------------------------------------------------------------------------------------- a run
@dataclass(kw_only=True)
class FrameState:
    frame: int
    timestamp: float
    state: str  # pyorbslam3.TrackingState name after the frame
    tracked_points: int
    map_changed: bool  # a big map change (loop closure, global BA) since the previous frame
    ms: float  # time in track_rgbd / track_monocular
    event: str = ""  # initialised, lost, relocalised, new map, map changed


@dataclass(kw_only=True)
class Orbslam3Run:
    trajectory: Trajectory  # every frame of ORB-SLAM3's largest map (camera-to-world)
    keyframes: Trajectory
    states: list[FrameState]
    frames: int  # frames of the sequence
    lost: list[int] = field(default_factory=list)  # frames not tracked, or without a pose in `trajectory`
    seconds: float = 0.0  # in ORB-SLAM3's track calls
    wall_s: float = 0.0  # the child process from start to exit (loading the vocabulary, tracking, saving)

    @property
    def fps(self) -> float:
        return len(self.states) / self.seconds if self.seconds > 0 else float("nan")

    def events(self) -> dict[str, int | None]:
        count = lambda name: sum(s.event == name for s in self.states)  # noqa: E731
        first = next((s.frame for s in self.states if s.event == "initialised"), None)
        return {
            "initialised_at": first,
            "lost": count("lost"),
            "relocalised": count("relocalised"),
            "new_maps": count("new map"),
            "map_changes": sum(s.map_changed for s in self.states),
        }

    def tracking_text(self) -> str:
        e = self.events()
        if e["initialised_at"] is None:
            return "never initialised"
        return (
            f"init at {e['initialised_at']}, lost {e['lost']}x, reloc {e['relocalised']}x, "
            f"new maps {e['new_maps']}, map changes {e['map_changes']}"
        )

    def summary(self) -> dict:
        return {
            "frames": self.frames,
            "posed": len(self.trajectory),
            "keyframes": len(self.keyframes),
            "lost": len(self.lost),
            "lost_frames": self.lost,
            "fps": self.fps,
            "wall_s": self.wall_s,
            "tracking": self.events(),
        }


def annotate(states: list[FrameState]) -> None:
    """Each frame's event from the sequence of tracking states: the first tracked frame is 'initialised';
    tracked after lost is 'relocalised'; not initialised again after having been so is ORB-SLAM3 starting a
    'new map' (the next tracked frame initialises it)."""
    was, started = "NO_IMAGES_YET", False
    for s in states:
        if s.state in TRACKED:
            s.event = "relocalised" if was in LOST else "" if was in TRACKED else "initialised"
            started = True
        elif s.state in LOST:
            s.event = "lost" if was not in LOST else ""
        elif started and (was in TRACKED or was in LOST):
            s.event = "new map"
        if s.map_changed and not s.event:
            s.event = "map changed"
        was = s.state


def read_progress(path: Path) -> tuple[list[str], list[FrameState]]:
    """(phases reached, frame states) of a worker's progress file, as far as it got."""
    phases, states = [], []
    if not path.is_file():
        return phases, states
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.startswith("# phase: "):
            phases.append(line.removeprefix("# phase: "))
        elif line and not line.startswith("#"):
            parts = line.split("\t")
            if len(parts) == 7:
                i, t, state, _, n, changed, ms = parts
                states.append(
                    FrameState(
                        frame=int(i),
                        timestamp=float(t),
                        state=state,
                        tracked_points=int(n),
                        map_changed=changed == "1",
                        ms=float(ms),
                    )
                )
    return phases, states


def read_euroc(path: Path, timestamps: np.ndarray) -> Trajectory:
    """ORB-SLAM3's EuRoC-format trajectory (nanoseconds), on the sequence's own timestamps (nearest)."""
    rows = [[float(v) for v in parts] for _, parts in text_lines(path)] if path.is_file() else []
    rows = [r for r in rows if len(r) == 8]
    if not rows:
        return Trajectory(np.zeros(0), np.zeros((0, 4, 4)))
    values = np.asarray(rows)
    idx = np.abs(values[:, :1] / 1e9 - np.asarray(timestamps)[None]).argmin(1)
    poses = np.tile(np.eye(4), (len(values), 1, 1))
    poses[:, :3, 3] = values[:, 1:4]
    for n, q in enumerate(values[:, 4:]):
        poses[n, :3, :3] = quat_to_matrix(q)
    order = np.argsort(idx, kind="stable")
    return Trajectory(np.asarray(timestamps, np.float64)[idx[order]], poses[order])


def write_states(path: Path, states: list[FrameState]) -> None:
    head = "# frame\ttimestamp\tstate\ttracked_points\tmap_changed\tms\tevent\n"
    body = "".join(
        f"{s.frame}\t{s.timestamp:.6f}\t{s.state}\t{s.tracked_points}\t{int(s.map_changed)}\t{s.ms:.2f}\t"
        f"{s.event}\n"
        for s in states
    )
    atomic_write_bytes(path, (head + body).encode())


def _death(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def run_orbslam3(
    key: str,
    sensor: str,
    folder: Path,
    associations: str,
    vocabulary: Path,
    out: Path,
    sequence: str,
    timestamps: np.ndarray,
    timeout_s: float | None = None,
) -> Orbslam3Run:
    """ORB-SLAM3 `sensor` (rgbd | mono) on folder/associations in a child process. Writes
    out/tracking_<key>.tsv (per-frame state and event) and, in out/orbslam3/, the job, ORB-SLAM3's own
    output (<key>.log) and the EuRoC files it saves; a crash, a hang past timeout_s or a failure in the child
    is one CreamError naming the sequence and the frame."""
    what = f"ORB-SLAM3 {SENSOR_NAMES[sensor]} ({key})"
    progress, raw = out / f"tracking_{key}.tsv", out / "orbslam3"
    job = {
        "vocabulary": str(vocabulary),
        "settings": str(folder / "orbslam3.yaml"),
        "sensor": sensor,
        "folder": str(folder),
        "associations": associations,
        "progress": str(progress),
        "trajectory": str(raw / f"{key}_frames.euroc.txt"),
        "keyframes": str(raw / f"{key}_keyframes.euroc.txt"),
    }
    job_file = raw / f"{key}.job.json"
    atomic_write_bytes(job_file, json.dumps(job, indent=2).encode())
    log_file = raw / f"{key}.log"
    tic = time.perf_counter()
    with open(log_file, "wb") as sink:
        child = subprocess.Popen(
            [sys.executable, str(WORKER), str(job_file)],
            stdout=sink,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        try:
            code = child.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
            code = None
        except BaseException:  # Ctrl-C: never leave ORB-SLAM3 running
            child.kill()
            child.wait()
            raise
    phases, states = read_progress(progress)
    if code != 0 or "done" not in phases:
        where = _where(phases, states, timestamps)
        how = (
            f"did not finish within slam.timeout_s={timeout_s} s"
            if code is None
            else f"crashed ({_death(code)})"
            if code < 0
            else f"failed ({_death(code)})"
        )
        last = _last_line(log_file)
        raise CreamError(
            f"{what} {how} on sequence {sequence} {where}; its output: {log_file}"
            + (f" (last line: {last})" if last else "")
            + "; rerun it, or leave this run out (mono=false / gt_depth=false / slam.backend=odometry)"
        )
    annotate(states)
    write_states(progress, states)
    trajectory = read_euroc(Path(job["trajectory"]), timestamps)
    keyframes = read_euroc(Path(job["keyframes"]), timestamps)
    # lost: no pose in the saved map, or not tracked (ORB-SLAM3 extrapolates a pose while recently lost)
    posed = set(np.round(trajectory.timestamps, 6).tolist())
    untracked = {s.frame for s in states if s.state not in TRACKED}
    stamps = np.round(np.asarray(timestamps, np.float64), 6)
    lost = [i for i, t in enumerate(stamps) if t not in posed or i in untracked]
    seconds, wall = sum(s.ms for s in states) / 1e3, time.perf_counter() - tic
    log.info(
        "%s: %d of %d frames posed in %.1f s (%.1f s with start-up)",
        what,
        len(trajectory),
        len(timestamps),
        seconds,
        wall,
    )
    return Orbslam3Run(
        trajectory=trajectory,
        keyframes=keyframes,
        states=states,
        frames=len(timestamps),
        lost=lost,
        seconds=seconds,
        wall_s=wall,
    )


def _where(phases: list[str], states: list[FrameState], timestamps: np.ndarray) -> str:
    if "loading" not in phases:
        return "while reading its frame list (before frame 0)"
    if "tracking" not in phases:
        return "while loading the vocabulary and settings (before frame 0)"
    if "saving" in phases:
        return "while saving its trajectory (after the last frame)"
    i = len(states)
    t = f", t={timestamps[i]:.6f}" if i < len(timestamps) else ""
    return f"at frame {i}{t} (frames 0-{i - 1} tracked)" if i else f"at frame 0{t}"


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1][:200] if lines else ""

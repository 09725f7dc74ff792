"""Embedded synthetic RGB-D world: procedural indoor rooms rendered by ray casting (see render.py).

It is the default dataset, so every cream command runs offline out of the box. Scenes are deterministic
per (seed, split, scene index): the layout and trajectory never depend on the resolution, and splits draw
from disjoint seed streams. Camera frame is OpenCV (x right, y down, z forward); depth is metric camera z.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import time
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from cream.data.render import CHECKER, NOISE, STRIPES, TILES, Material, Scene, Shape, render_frames
from cream.data.transforms import MIRROR
from cream.errors import cannot_write
from cream.io import temp_beside
from cream.protocol import in_caps

log = logging.getLogger("cream.data.synthetic")

GAZES = ("sweep", "objects")  # how the camera heading moves along the walk (WorldSpec.gaze)
RENDER_VERSION = 1  # bump when the renderer's output changes, so stale caches are not reused
_CAMERA_CLEARANCE = 0.45  # metres between the camera path and any object's bounding circle
_WALL_MARGIN = 0.8  # metres between the camera path and the walls


@dataclass(frozen=True, kw_only=True)
class WorldSpec:
    seed: int = 0
    height: int = 120
    width: int = 160
    hfov_deg: float = 60.0  # horizontal field of view -> fx = fy
    frames_per_scene: int = 40
    scenes: tuple[tuple[str, int], ...] = (("train", 30), ("val", 4), ("test", 4))
    rgb_noise: float = 0.0  # std of additive gaussian noise on RGB in [0,1] units
    depth_noise: float = 0.0  # relative std of multiplicative depth noise
    fps: float = 30.0  # frames per second along the trajectory (low for training variety, 30 for SLAM)
    gaze: str = "sweep"  # sweep: a random heading sweep (training); objects: keep furniture in view (SLAM)

    def key(self) -> str:
        """Short stable hash of all fields (and the renderer version), used as the cache folder name."""
        blob = json.dumps({"render_version": RENDER_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    def num_scenes(self, split: str) -> int:
        counts = dict(self.scenes)
        if split not in counts:
            raise ValueError(f"unknown split {split!r}; this WorldSpec has {sorted(counts)}")
        return counts[split]


def intrinsics(spec: WorldSpec) -> np.ndarray:
    """Pinhole K with square pixels; pixel centres sit at integer coordinates, so cx = (W - 1) / 2."""
    f = (spec.width / 2) / np.tan(np.radians(spec.hfov_deg) / 2)
    return np.array([[f, 0, (spec.width - 1) / 2], [0, f, (spec.height - 1) / 2], [0, 0, 1]], np.float32)


def _seed_sequence(spec: WorldSpec, split: str, scene: int) -> np.random.SeedSequence:
    # The split name's CRC keeps split streams disjoint, including for custom split names.
    return np.random.SeedSequence([spec.seed, zlib.crc32(split.encode()), scene])


# ------------------------------------------------------------------------------------------ trajectory
def _look(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Camera-to-world rotations (N,3,3) whose columns are the OpenCV camera axes in the z-up world."""
    fwd = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1)
    right = np.stack([np.sin(yaw), -np.cos(yaw), np.zeros_like(yaw)], -1)
    down = np.cross(fwd, right)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    return np.stack([c * right + s * down, c * down - s * right, fwd], -1)


def _free(x: np.ndarray, y: np.ndarray, yaw: np.ndarray | float, room: tuple) -> np.ndarray:
    """Horizontal distance to the wall straight ahead."""
    c, s = np.cos(yaw), np.sin(yaw)
    free_x = np.where(c > 0, room[0] - x, x) / np.maximum(np.abs(c), 1e-6)
    free_y = np.where(s > 0, room[1] - y, y) / np.maximum(np.abs(s), 1e-6)
    return np.minimum(free_x, free_y)


def _mean_log_free(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, room: tuple) -> float:
    """Mean log distance to the wall straight ahead along a walk."""
    return float(np.mean(np.log(_free(x, y, yaw, room))))


def _walk(rng: np.random.Generator, room: tuple[float, float, float], t: np.ndarray) -> dict[str, np.ndarray]:
    """Smooth Lissajous walk that keeps clear of the walls: position and yaw/pitch/roll per time in t."""
    width, depth, _ = room
    amp = np.array([width, depth]) / 2 - _WALL_MARGIN
    a = amp * rng.uniform(0.4, 1.0, 2)
    w = rng.uniform(0.15, 0.45, 2) * rng.choice([-1, 1], 2)  # rad/s: walking speed up to ~1 m/s
    ph = rng.uniform(0, 2 * np.pi, 5)
    x = width / 2 + a[0] * np.sin(w[0] * t + ph[0])
    y = depth / 2 + a[1] * np.sin(w[1] * t + ph[1])
    z = rng.uniform(1.15, 1.55) + 0.1 * np.sin(rng.uniform(0.5, 1.5) * t + ph[2])
    sweep = rng.uniform(-0.5, 0.5) * t + rng.uniform(0.3, 0.9) * np.sin(rng.uniform(0.5, 1.2) * t + ph[3])
    # Of a few random headings keep the one that sees farthest on average, so that sequences look into
    # the room (and at its furniture) rather than at the nearest wall.
    bases = rng.uniform(-np.pi, np.pi, 6)
    yaw = sweep + bases[np.argmax([_mean_log_free(x, y, b + sweep, room) for b in bases])]
    pitch = rng.uniform(-0.4, 0.0) + 0.08 * np.sin(rng.uniform(0.5, 1.5) * t + ph[4])
    roll = rng.uniform(-0.04, 0.04) + 0.02 * np.sin(1.3 * t + ph[0])
    return {"xyz": np.stack([x, y, z], -1), "yaw": yaw, "pitch": pitch, "roll": roll}


def _poses(walk: dict[str, np.ndarray]) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(walk["yaw"]), 1, 1))
    poses[:, :3, :3] = _look(walk["yaw"], walk["pitch"], walk["roll"])
    poses[:, :3, 3] = walk["xyz"]
    return poses


def face_objects(
    walk: dict[str, np.ndarray], t: np.ndarray, world: Scene, hfov: float, max_turn: float = 1.0
) -> np.ndarray:
    """Headings along the walk that keep the furniture in view, as a hand-held camera operator would: the
    path through (time, heading) that best trades the objects seen (weighted by angular size; objects nearer
    than about 1 m count less) and the distance to the wall ahead against turning, at most max_turn rad/s
    (dynamic programming over 5-degree bins every 0.2 s). Returns yaw per time in t."""
    order = np.argsort(t, kind="stable")
    grid = np.arange(t.min(), t.max() + 0.2, 0.2)
    xy = np.stack([np.interp(grid, t[order], walk["xyz"][order, k]) for k in (0, 1)], -1)
    bins = np.radians(np.arange(0, 360, 5.0))
    score = np.stack([np.log(_free(xy[:, 0], xy[:, 1], b, world.room)) for b in bins], 1)  # (T, B)
    for s in world.shapes:
        d = np.array(s.center[:2]) - xy
        dist = np.maximum(np.linalg.norm(d, axis=1), 0.3)
        size = np.clip(2 * _footprint_radius(s) / dist, 0, 0.5) * min(1.0, s.size[2] + 0.3)
        size *= np.clip((dist - 0.6) / 0.8, 0, 1)  # an object filling the view from up close is no help
        off = np.cos(np.arctan2(d[:, 1], d[:, 0])[:, None] - bins[None])  # cos of the angle off the axis
        score += 3.0 * size[:, None] * np.clip((off - np.cos(hfov / 2)) / (1 - np.cos(hfov / 2)), 0, 1)
    turn = np.abs(np.angle(np.exp(1j * (bins[:, None] - bins[None]))))  # (B, B) turn between bins
    penalty = np.where(turn <= max_turn * 0.2 + 1e-9, 0.5 * turn, np.inf)
    total, back = score[0].copy(), np.zeros(score.shape, np.int64)
    for k in range(1, len(grid)):
        cost = total[None, :] - penalty  # [to, from]
        back[k] = np.argmax(cost, 1)
        total = cost[np.arange(len(bins)), back[k]] + score[k]
    path = [int(np.argmax(total))]
    for k in range(len(grid) - 1, 0, -1):
        path.append(int(back[k][path[-1]]))
    yaw = np.unwrap(bins[path[::-1]])
    # A moving average over 0.6 s rounds off the 5-degree steps, then the headings go to the times in t.
    yaw = np.convolve(np.pad(yaw, 1, mode="edge"), np.ones(3) / 3, "valid")
    return np.interp(t, grid, yaw)


# --------------------------------------------------------------------------------------------- layout
def _colour(rng: np.random.Generator, lo: float, hi: float) -> tuple[float, float, float]:
    base = rng.uniform(lo, hi)
    return tuple(float(c) for c in np.clip(base * rng.uniform(0.6, 1.4, 3), 0.02, 1.0))


def _material(rng: np.random.Generator, kinds: list[int], salt: int, scale: tuple[float, float]) -> Material:
    return Material(
        kind=int(rng.choice(kinds)),
        col_a=_colour(rng, 0.25, 0.85),
        col_b=_colour(rng, 0.1, 0.7),
        scale=float(rng.uniform(*scale)),
        noise=float(rng.uniform(0.2, 0.6)),
        salt=salt,
    )


def _room_materials(rng: np.random.Generator) -> tuple[Material, ...]:
    floor = _material(rng, [CHECKER, TILES], 0, (0.3, 0.8))  # tiles: perspective gradient cue
    ceiling = Material(
        kind=NOISE, col_a=_colour(rng, 0.75, 0.95), col_b=_colour(rng, 0.6, 0.8), scale=1.5, noise=0.2, salt=1
    )
    wall = _material(rng, [NOISE, STRIPES, TILES], 2, (0.2, 1.0))
    # Opposite walls share a material (as painted rooms do); the other pair gets its own.
    wall2 = _material(rng, [NOISE, STRIPES], 3, (0.2, 1.0)) if rng.random() < 0.5 else wall
    return (floor, ceiling, wall, wall, wall2, wall2)


def _fits(xy: np.ndarray, radius: float, room: tuple, path: np.ndarray, placed: list) -> bool:
    """Inside the room, clear of the camera path and not overlapping floor objects already placed."""
    if np.any(xy - radius < 0.02) or xy[0] + radius > room[0] - 0.02 or xy[1] + radius > room[1] - 0.02:
        return False
    if np.min(np.linalg.norm(path - xy, axis=1)) < radius + _CAMERA_CLEARANCE:
        return False
    return all(np.linalg.norm(xy - c) > radius + r for c, r in placed)


def _floor_shape(rng: np.random.Generator, salt: int) -> Shape:
    kind = rng.choice(["box", "box", "cylinder", "sphere"])
    mat = _material(rng, [NOISE, STRIPES, CHECKER], salt, (0.1, 0.5))
    if kind == "box":
        tall = rng.random() < 0.25
        size = (
            rng.uniform(0.15, 0.7),
            rng.uniform(0.15, 0.7),
            rng.uniform(1.6, 2.2) if tall else rng.uniform(0.3, 1.1),
        )
        return Shape(
            kind="box",
            center=(0.0, 0.0, 0.0),
            size=tuple(map(float, size)),
            yaw=float(rng.uniform(0, np.pi)),
            material=mat,
        )
    if kind == "cylinder":
        r = rng.uniform(0.1, 0.4)
        return Shape(
            kind="cylinder",
            center=(0.0, 0.0, 0.0),
            size=(float(r), float(r), float(rng.uniform(0.3, 2.0))),
            yaw=0.0,
            material=mat,
        )
    r = float(rng.uniform(0.15, 0.45))
    return Shape(kind="sphere", center=(0.0, 0.0, r), size=(r, r, r), yaw=0.0, material=mat)


def _footprint_radius(s: Shape) -> float:
    return float(np.hypot(s.size[0], s.size[1])) if s.kind == "box" else s.size[0]


def _on_top(rng: np.random.Generator, box: Shape, salt: int) -> Shape | None:
    """A small sphere or cylinder resting on a box top (only on boxes below camera height)."""
    hx, hy, h = box.size
    r = float(min(hx, hy) * rng.uniform(0.4, 0.9))
    if h > 1.2 or r < 0.08:
        return None
    x, y = box.center[0], box.center[1]
    mat = _material(rng, [NOISE, STRIPES], salt, (0.05, 0.3))
    if rng.random() < 0.5:
        return Shape(kind="sphere", center=(x, y, h + r), size=(r, r, r), yaw=0.0, material=mat)
    return Shape(
        kind="cylinder", center=(x, y, h), size=(r, r, float(rng.uniform(0.1, 0.4))), yaw=0.0, material=mat
    )


def _place_shapes(rng: np.random.Generator, room: tuple, path: np.ndarray) -> list[Shape]:
    shapes: list[Shape] = []
    placed: list[tuple[np.ndarray, float]] = []
    target = rng.integers(4, 11)
    for attempt in range(60):  # rejection sampling; small rooms with long walks simply get fewer objects
        if len(placed) >= target:
            break
        proto = _floor_shape(rng, 10 + attempt)
        radius = _footprint_radius(proto)
        xy = rng.uniform([radius, radius], [room[0] - radius, room[1] - radius])
        if not _fits(xy, radius, room, path, placed):
            continue
        centre = (float(xy[0]), float(xy[1]), proto.center[2])
        shape = Shape(kind=proto.kind, center=centre, size=proto.size, yaw=proto.yaw, material=proto.material)
        shapes.append(shape)
        placed.append((xy, radius))
        if shape.kind == "box" and rng.random() < 0.5:
            extra = _on_top(rng, shape, 100 + attempt)
            shapes += [extra] if extra is not None else []
    return shapes


def make_scene(rng: np.random.Generator, room: tuple[float, float, float], path: np.ndarray) -> Scene:
    """Materials, objects and lights for a room; objects stay clear of the camera positions `path` (M,2)."""
    surfaces = _room_materials(rng)
    shapes = _place_shapes(rng, room, path)
    az, el = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.2)
    sun_dir = (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el)))
    lamp_pos = (float(rng.uniform(0.3, 0.7) * room[0]), float(rng.uniform(0.3, 0.7) * room[1]), room[2] - 0.3)
    return Scene(
        room=room,
        surfaces=surfaces,
        shapes=tuple(shapes),
        sun_dir=sun_dir,
        ambient=float(rng.uniform(0.2, 0.35)),
        sun=float(rng.uniform(0.35, 0.6)),
        lamp_pos=lamp_pos,
        lamp=float(rng.uniform(1.0, 3.0)),
    )


def build_scene(spec: WorldSpec, split: str, scene: int) -> tuple[Scene, np.ndarray, np.ndarray]:
    """Scene layout, camera-to-world poses (N,4,4) and timestamps (N,), independent of the resolution."""
    room_rng, traj_rng, layout_rng, _ = (
        np.random.default_rng(s) for s in _seed_sequence(spec, split, scene).spawn(4)
    )
    room = (float(room_rng.uniform(3, 8)), float(room_rng.uniform(3, 8)), float(room_rng.uniform(2.4, 3.2)))
    n = spec.frames_per_scene
    timestamps = np.arange(n, dtype=np.float64) / spec.fps
    # Objects are kept clear of a dense sampling of the path, not only of the frames.
    dense = np.linspace(0, timestamps[-1], 4 * n)
    t = np.concatenate([timestamps, dense])
    walk = _walk(traj_rng, room, t)
    world = make_scene(layout_rng, room, walk["xyz"][:, :2])
    if spec.gaze == "objects":
        walk["yaw"] = face_objects(walk, t, world, np.radians(spec.hfov_deg))
    elif spec.gaze not in GAZES:
        raise ValueError(f"unknown gaze {spec.gaze!r} (valid: {', '.join(GAZES)})")
    return world, _poses(walk)[:n], timestamps


def render_scene(spec: WorldSpec, split: str, scene: int) -> dict[str, np.ndarray]:
    """Render one sequence: rgb uint8 (N,H,W,3), depth float32 (N,H,W), K (3,3), poses (N,4,4), timestamps."""
    spec.num_scenes(split)  # validates the split name
    world, poses, timestamps = build_scene(spec, split, scene)
    K = intrinsics(spec)
    rgb, depth, _ = render_frames(world, K, poses, spec.height, spec.width)
    noise_rng = np.random.default_rng(_seed_sequence(spec, split, scene).spawn(4)[3])
    if spec.rgb_noise > 0:
        noisy = rgb / 255.0 + noise_rng.normal(0, spec.rgb_noise, rgb.shape)
        rgb = np.round(np.clip(noisy, 0, 1) * 255).astype(np.uint8)
    if spec.depth_noise > 0:
        depth = (depth * (1 + noise_rng.normal(0, spec.depth_noise, depth.shape))).astype(np.float32)
        depth[depth < 0] = 0
    return {"rgb": rgb, "depth": depth, "K": K, "poses": poses, "timestamps": timestamps}


# -------------------------------------------------------------------------------------------- caching
def _render_split(spec: WorldSpec, split: str) -> dict[str, np.ndarray]:
    n_scenes = spec.num_scenes(split)
    log.info(
        "rendering %d %s scenes x %d frames at %dx%d",
        n_scenes,
        split,
        spec.frames_per_scene,
        spec.width,
        spec.height,
    )
    start = time.perf_counter()
    parts = [render_scene(spec, split, i) for i in range(n_scenes)]
    frames = spec.frames_per_scene
    out = {k: np.concatenate([p[k] for p in parts]) for k in ("rgb", "depth", "poses", "timestamps")}
    out["K"] = intrinsics(spec)
    out["scene_id"] = np.repeat(np.arange(n_scenes, dtype=np.int32), frames)
    out["frame_id"] = np.tile(np.arange(frames, dtype=np.int32), n_scenes)
    log.info("rendered %s split (%d frames) in %.1f s", split, len(out["rgb"]), time.perf_counter() - start)
    return out


def _read(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


CACHE_FIX = "set paths.data_dir=<a writable folder>, or dataset.root=<folder> for this cache alone"


def load_split(cache_dir: str | Path, spec: WorldSpec, split: str) -> dict[str, np.ndarray]:
    """All frames of a split, rendered on first use and cached as cache_dir/<spec.key()>/<split>.npz."""
    folder = Path(cache_dir) / spec.key()
    path = folder / f"{split}.npz"
    if path.exists():
        log.info("loading cached synthetic %s split from %s", split, path)
        return _read(path)
    try:  # a read-only data_dir fails here, before minutes of rendering
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise cannot_write(f"the synthetic world cache {folder}", err, CACHE_FIX) from err
    arrays = _render_split(spec, split)
    # Unique tmp name per writer, then an atomic rename: concurrent ranks may both render, but a reader
    # only ever sees a complete file under the final name.
    fd, tmp = temp_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise cannot_write(path, err, CACHE_FIX) from err
        raise
    log.info("cached synthetic %s split at %s", split, path)
    return arrays


# -------------------------------------------------------------------------------------------- dataset
class SyntheticDepthDataset(torch.utils.data.Dataset):
    """Frames of a split as cream batches: image, depth, valid, K, pose, index."""

    def __init__(
        self,
        arrays: dict,
        *,
        min_depth: float = 1e-3,
        max_depth: float = 10.0,
        hflip: bool = False,
        seed: int = 0,
    ) -> None:
        self.rgb, self.depth, self.poses = arrays["rgb"], arrays["depth"], arrays["poses"]
        self.K = np.asarray(arrays["K"], np.float32)
        self.min_depth, self.max_depth = min_depth, max_depth
        self.hflip, self.seed = hflip, seed
        self.scene_id = arrays.get("scene_id")  # absent in arrays made by hand: one scene

    def __len__(self) -> int:
        return len(self.rgb)

    def flipped(self, i: int) -> bool:
        """Whether frame i is served mirrored (a per-frame draw from (seed, i): the same every epoch)."""
        return bool(self.hflip and np.random.default_rng([self.seed, i]).random() < 0.5)

    def scenes(self) -> np.ndarray:
        """The scene (camera walk) of each frame (N,): frames of a scene are consecutive, in walk order."""
        if self.scene_id is None:
            return np.zeros(len(self), np.int64)
        return np.asarray(self.scene_id)

    def __getitem__(self, i: int) -> dict:
        return self.frame(i, self.flipped(i))

    def window(self, indices: list[int]) -> list[dict]:
        """Frames `indices` (a video window: the target, then its sources) mirrored as the target is, each
        with its view's camera-to-world pose (T_wc @ MIRROR when mirrored, cream.data.windows)."""
        flip = self.flipped(indices[0])
        frames = [self.frame(j, flip) for j in indices]
        if flip:
            for f in frames:
                f["pose"] = torch.from_numpy((self.poses[f["index"]] @ MIRROR).astype(np.float32))
        return frames

    def frame(self, i: int, flip: bool) -> dict:
        """Frame i as a cream batch, mirrored (and its intrinsics with it) if `flip`."""
        rgb, depth = self.rgb[i], self.depth[i]
        K = (self.K[i] if self.K.ndim == 3 else self.K).copy()
        if flip:
            rgb, depth = rgb[:, ::-1], depth[:, ::-1]
            K[0, 2] = rgb.shape[1] - 1 - K[0, 2]
        depth_t = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))[None]
        valid = in_caps(depth_t, self.min_depth, self.max_depth)
        return {
            "image": torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float() / 255.0,
            "depth": torch.where(valid, depth_t, torch.zeros_like(depth_t)),
            "valid": valid,
            "K": torch.from_numpy(K),
            "pose": torch.from_numpy(self.poses[i].astype(np.float32)),
            "index": int(i),
        }

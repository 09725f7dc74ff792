"""The embedded synthetic RGB-D world: determinism, geometry, caching and the Dataset view."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cream.data import synthetic
from cream.data.render import CEILING, FLOOR, render_frames
from cream.data.synthetic import SyntheticDepthDataset, WorldSpec, build_scene, load_split, render_scene

TINY = WorldSpec(height=48, width=64, frames_per_scene=8, scenes=(("train", 2), ("val", 1), ("test", 1)))


@pytest.fixture(scope="module")
def scene0() -> dict[str, np.ndarray]:
    return render_scene(TINY, "train", 0)


def _backproject(depth: np.ndarray, K: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (H,W,3) of a depth map seen by a camera-to-world pose."""
    v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
    pix = np.stack([u, v, np.ones_like(u)], -1).astype(np.float64)
    cam = (pix @ np.linalg.inv(K.astype(np.float64)).T) * depth[..., None]
    return cam @ pose[:3, :3].T + pose[:3, 3]


def test_render_scene_keys_shapes_dtypes(scene0: dict) -> None:
    n, h, w = TINY.frames_per_scene, TINY.height, TINY.width
    assert scene0["rgb"].shape == (n, h, w, 3) and scene0["rgb"].dtype == np.uint8
    assert scene0["depth"].shape == (n, h, w) and scene0["depth"].dtype == np.float32
    assert scene0["K"].shape == (3, 3) and scene0["K"].dtype == np.float32
    assert scene0["poses"].shape == (n, 4, 4) and scene0["poses"].dtype == np.float64
    np.testing.assert_allclose(scene0["timestamps"], np.arange(n) / 30.0)
    np.testing.assert_allclose(scene0["K"][0, 0], scene0["K"][1, 1])
    assert scene0["rgb"].std() > 10  # textured, not a flat image


def test_deterministic_per_seed_and_distinct_across_seeds_and_splits(scene0: dict) -> None:
    again = render_scene(TINY, "train", 0)
    for k in scene0:
        assert scene0[k].tobytes() == again[k].tobytes(), k
    others = [
        render_scene(TINY, "train", 1),
        render_scene(TINY, "val", 0),
        render_scene(WorldSpec(**{**TINY.__dict__, "seed": 1}), "train", 0),
    ]
    for other in others:
        assert not np.array_equal(other["rgb"], scene0["rgb"])
        assert not np.allclose(other["poses"], scene0["poses"])


def test_layout_does_not_depend_on_resolution() -> None:
    big = WorldSpec(**{**TINY.__dict__, "height": 96, "width": 128})
    small_scene, small_poses, _ = build_scene(TINY, "test", 0)
    big_scene, big_poses, _ = build_scene(big, "test", 0)
    assert small_scene == big_scene
    np.testing.assert_array_equal(small_poses, big_poses)


def test_depth_positive_and_inside_room(scene0: dict) -> None:
    world, poses, _ = build_scene(TINY, "train", 0)
    assert np.all(scene0["depth"] > 0)  # closed room: every ray hits something
    assert scene0["depth"].max() <= np.linalg.norm(world.room) + 1e-3
    cams = poses[:, :3, 3]
    assert np.all((cams[:, :2] > 0) & (cams[:, :2] < world.room[:2]))
    assert np.all((cams[:, 2] >= 1.0) & (cams[:, 2] <= 1.7))


def test_camera_never_inside_an_object() -> None:
    for split, scene in [("train", i) for i in range(6)] + [("val", 0), ("test", 0)]:
        world, poses, _ = build_scene(TINY, split, scene)
        assert len(world.shapes) > 0
        for cam in poses[:, :3, 3]:
            for s in world.shapes:
                rel = cam - np.array([s.center[0], s.center[1], 0.0])
                if s.kind == "sphere":
                    assert np.linalg.norm(cam - np.array(s.center)) > s.size[0]
                    continue
                inside_z = s.center[2] <= cam[2] <= s.center[2] + s.size[2]
                if s.kind == "cylinder":
                    assert not (inside_z and np.hypot(rel[0], rel[1]) < s.size[0])
                else:
                    c, sn = np.cos(s.yaw), np.sin(s.yaw)
                    lx, ly = c * rel[0] + sn * rel[1], -sn * rel[0] + c * rel[1]
                    assert not (inside_z and abs(lx) < s.size[0] and abs(ly) < s.size[1])


def _objects_in_view(world, poses: np.ndarray, half_fov: float) -> np.ndarray:
    """Per pose: is some object's centre within half_fov of the heading and farther than 0.8 m."""
    fwd, cams = poses[:, :2, 2], poses[:, :2, 3]
    fwd = fwd / np.linalg.norm(fwd, axis=1, keepdims=True)
    seen = np.zeros(len(poses), bool)
    for s in world.shapes:
        d = np.array(s.center[:2]) - cams
        dist = np.linalg.norm(d, axis=1)
        seen |= ((d * fwd).sum(1) / dist > np.cos(half_fov)) & (dist > 0.8)
    return seen


def test_slam_gaze_keeps_furniture_in_view_and_turns_smoothly() -> None:
    """gaze=objects (the SLAM sequences) turns the camera toward the furniture along the same walk; the
    training default (sweep) may face a bare wall for seconds, which no odometry can track."""
    sweep_seen, objects_seen = [], []
    for scene in range(6):
        spec = WorldSpec(frames_per_scene=300, fps=30.0, scenes=(("test", 6),))
        world, sweep, _ = build_scene(spec, "test", scene)
        world2, poses, _ = build_scene(WorldSpec(**{**spec.__dict__, "gaze": "objects"}), "test", scene)
        assert world2 == world and np.array_equal(poses[:, :3, 3], sweep[:, :3, 3])  # only the heading
        sweep_seen.append(_objects_in_view(world, sweep, np.radians(25)).mean())
        objects_seen.append(_objects_in_view(world, poses, np.radians(25)).mean())
        yaw = np.unwrap(np.arctan2(poses[:, 1, 2], poses[:, 0, 2]))
        assert np.abs(np.diff(yaw)).max() * 30.0 <= 1.0 + 1e-6  # rad/s: a hand-held operator's turn
    assert min(objects_seen) > 0.95 and np.mean(objects_seen) > np.mean(sweep_seen) + 0.1
    with pytest.raises(ValueError, match="unknown gaze 'up'"):
        build_scene(WorldSpec(gaze="up"), "test", 0)


def test_depth_K_and_poses_are_mutually_consistent(scene0: dict) -> None:
    K, poses, depth = scene0["K"].astype(np.float64), scene0["poses"], scene0["depth"]
    a, b = 0, 5
    assert np.linalg.norm(poses[a, :3, 3] - poses[b, :3, 3]) > 0.01  # the camera really moved
    world = _backproject(depth[a], K, poses[a]).reshape(-1, 3)
    cam_b = (world - poses[b, :3, 3]) @ poses[b, :3, :3]  # world -> camera b (R^T applied on the right)
    uvw = cam_b @ K.T
    u, v = np.round(uvw[:, 0] / uvw[:, 2]).astype(int), np.round(uvw[:, 1] / uvw[:, 2]).astype(int)
    inside = (cam_b[:, 2] > 0) & (u >= 0) & (u < TINY.width) & (v >= 0) & (v < TINY.height)
    assert inside.mean() > 0.5
    seen = depth[b][v[inside], u[inside]]
    rel_err = np.abs(seen - cam_b[inside, 2]) / cam_b[inside, 2]
    assert np.mean(rel_err < 0.03) > 0.9  # the rest: occlusion boundaries and pixel rounding


def test_floor_and_ceiling_heights() -> None:
    world, poses, _ = build_scene(TINY, "train", 0)
    K = synthetic.intrinsics(TINY)
    _, depth, sid = render_frames(world, K, poses[:2], TINY.height, TINY.width)
    pts = _backproject(depth[0], K, poses[0])
    floor, ceiling = sid[0] == FLOOR, sid[0] == CEILING
    assert floor.sum() > 20
    np.testing.assert_allclose(pts[floor][:, 2], 0.0, atol=2e-3)
    if ceiling.any():
        np.testing.assert_allclose(pts[ceiling][:, 2], world.room[2], atol=5e-3)


def test_sensor_noise_changes_images_but_not_geometry(scene0: dict) -> None:
    noisy = render_scene(WorldSpec(**{**TINY.__dict__, "rgb_noise": 0.05, "depth_noise": 0.01}), "train", 0)
    assert not np.array_equal(noisy["rgb"], scene0["rgb"])
    rel = np.abs(noisy["depth"] / scene0["depth"] - 1)
    assert 0.001 < rel.mean() < 0.05
    np.testing.assert_array_equal(noisy["poses"], scene0["poses"])


def test_load_split_caches_once_and_reuses(tmp_path, monkeypatch) -> None:
    calls = []
    real = synthetic.render_scene
    monkeypatch.setattr(synthetic, "render_scene", lambda *a: calls.append(a) or real(*a))
    first = load_split(tmp_path, TINY, "train")
    path = tmp_path / TINY.key() / "train.npz"
    assert path.exists() and len(calls) == 2
    assert [p.name for p in path.parent.iterdir()] == ["train.npz"]  # no tmp file left behind
    mtime = path.stat().st_mtime_ns
    second = load_split(tmp_path, TINY, "train")
    assert len(calls) == 2 and path.stat().st_mtime_ns == mtime
    assert set(first) == {"rgb", "depth", "K", "poses", "timestamps", "scene_id", "frame_id"}
    for k in first:
        np.testing.assert_array_equal(first[k], second[k])
    n = 2 * TINY.frames_per_scene
    assert first["rgb"].shape[0] == n and first["K"].shape == (3, 3)
    assert first["scene_id"].dtype == np.int32 and first["frame_id"].dtype == np.int32
    np.testing.assert_array_equal(first["scene_id"], np.repeat([0, 1], TINY.frames_per_scene))
    np.testing.assert_array_equal(
        first["frame_id"][: TINY.frames_per_scene], np.arange(TINY.frames_per_scene)
    )


def test_spec_key_and_unknown_split() -> None:
    assert TINY.key() == WorldSpec(**TINY.__dict__).key()
    assert TINY.key() != WorldSpec(**{**TINY.__dict__, "depth_noise": 0.01}).key()
    with pytest.raises(ValueError, match="unknown split 'bogus'"):
        render_scene(TINY, "bogus", 0)


def _arrays(scene: dict) -> dict:
    return {**scene, "scene_id": np.zeros(len(scene["rgb"]), np.int32)}


def test_dataset_items_and_valid_mask(scene0: dict) -> None:
    arrays = _arrays(scene0)
    arrays["depth"] = scene0["depth"].copy()
    arrays["depth"][0, 0, 0] = 0.0  # an invalid pixel
    arrays["depth"][0, 0, 1] = np.nan
    ds = SyntheticDepthDataset(arrays, max_depth=2.5)
    assert len(ds) == TINY.frames_per_scene
    item = ds[0]
    h, w = TINY.height, TINY.width
    assert item["image"].shape == (3, h, w) and item["image"].dtype == torch.float32
    assert 0 <= item["image"].min() and item["image"].max() <= 1
    assert item["depth"].shape == (1, h, w) and item["depth"].dtype == torch.float32
    assert item["valid"].shape == (1, h, w) and item["valid"].dtype == torch.bool
    assert item["K"].dtype == torch.float32 and item["pose"].shape == (4, 4) and item["index"] == 0
    d = torch.from_numpy(arrays["depth"][0])[None]
    expected = (d > 1e-3) & (d < 2.5)
    assert torch.equal(item["valid"], expected) and not item["valid"][0, 0, :2].any()
    assert torch.all(item["depth"][~item["valid"]] == 0)
    assert 0 < item["valid"].float().mean() < 1


def test_hflip_flips_image_depth_and_cx(scene0: dict) -> None:
    arrays = _arrays(scene0)
    arrays["K"] = scene0["K"].copy()
    arrays["K"][0, 2] = 20.0  # off-centre, so the flip visibly moves cx
    plain = SyntheticDepthDataset(arrays)
    flip = SyntheticDepthDataset(arrays, hflip=True, seed=3)
    flipped = 0
    for i in range(len(plain)):
        a, b = plain[i], flip[i]
        assert torch.equal(b["image"], flip[i]["image"])  # per-sample RNG: repeatable
        if torch.equal(a["image"], b["image"]):
            assert b["K"][0, 2] == 20.0
            continue
        flipped += 1
        assert torch.equal(b["image"], a["image"].flip(-1)) and torch.equal(b["depth"], a["depth"].flip(-1))
        assert b["K"][0, 2] == TINY.width - 1 - 20.0 and b["K"][1, 2] == a["K"][1, 2]
    assert 0 < flipped < len(plain)

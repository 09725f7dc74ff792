"""Transforms: nearest-neighbour depth, intrinsics through every resize/crop/flip/roll, deterministic eval."""

from __future__ import annotations

import numpy as np
import pytest

from cream.data.transforms import (
    AugmentSpec,
    Frame,
    crop,
    eval_transform,
    hflip,
    intrinsics_matrix,
    nearest_resize,
    resize,
    rotate,
    train_transform,
)


def plane_frame(h: int = 48, w: int = 63) -> Frame:
    """A fronto-parallel plane at 2 m with holes, seen by a camera with known K and pose."""
    depth = np.full((h, w), 2.0, np.float32)
    depth[::5, ::3] = 0.0
    depth[:, : w // 2] += 1.0  # a step: blending would invent 2.5 m
    rgb = np.random.default_rng(0).integers(0, 255, (h, w, 3), dtype=np.uint8)
    pose = np.eye(4)
    pose[:3, 3] = (1.0, 2.0, 3.0)
    return Frame(rgb=rgb, depth=depth, K=intrinsics_matrix(50.0, 52.0, 31.5, 23.5), pose=pose)


def world_points(f: Frame) -> np.ndarray:
    """World point per valid pixel (from depth, K and pose): what every geometric transform must preserve."""
    v, u = np.nonzero(f.depth > 0)
    z = f.depth[v, u]
    cam = np.stack([(u - f.K[0, 2]) / f.K[0, 0] * z, (v - f.K[1, 2]) / f.K[1, 1] * z, z], 1)
    return cam @ f.pose[:3, :3].T + f.pose[:3, 3]


def test_nearest_resize_never_invents_values():
    f = plane_frame()
    for h, w in ((24, 32), (96, 128), (37, 51)):
        out = nearest_resize(f.depth, h, w)
        assert out.shape == (h, w) and set(np.unique(out)) <= set(np.unique(f.depth))


@pytest.mark.parametrize(
    "step",
    [
        lambda f: resize(f, 16, 21),  # 1/3: new pixel centres fall on old ones
        lambda f: crop(f, 5, 7, 30, 40),
        hflip,
        lambda f: rotate(f, 0.0),
    ],
)
def test_k_and_pose_follow_the_image(step):
    f = plane_frame()
    g = step(f)
    # The same scene points must come out of every transformed frame (a subset after crops/resizes).
    before = {tuple(p) for p in np.round(world_points(f), 3)}
    after = np.round(world_points(g), 3)
    assert len(after) > 0
    hits = np.mean([tuple(p) in before for p in after])
    assert hits == 1.0


def test_resize_k_uses_pixel_centres():
    K = resize(plane_frame(48, 64), 24, 32).K
    np.testing.assert_allclose([K[0, 0], K[1, 1]], [25.0, 26.0])
    np.testing.assert_allclose(K[0, 2], (31.5 + 0.5) / 2 - 0.5)  # the image centre stays the centre


def test_rotation_keeps_k_and_depth_values_and_rolls_the_pose():
    f = plane_frame()
    g = rotate(f, 3.0)
    np.testing.assert_array_equal(g.K, f.K)
    assert set(np.unique(g.depth)) <= set(np.unique(f.depth))  # nearest: no blends across the step
    assert (g.depth == 0).sum() > (f.depth == 0).sum()  # pixels from outside are invalid, not extrapolated
    assert not np.allclose(g.pose, f.pose) and np.allclose(g.pose[:3, 3], f.pose[:3, 3])


def test_train_transform_output_and_k():
    f = plane_frame(120, 160)
    spec = AugmentSpec(scale=(1.1, 1.1), hflip=False, rotate_deg=0.0)
    out = train_transform(f, 48, 64, spec, np.random.default_rng(1))
    assert (
        out.rgb.shape == (48, 64, 3)
        and out.rgb.dtype == np.float32
        and 0 <= out.rgb.min() <= out.rgb.max() <= 1
    )
    assert out.depth.shape == (48, 64) and set(np.unique(out.depth)) <= set(np.unique(f.depth))
    np.testing.assert_allclose(out.K[0, 0], 50.0 * round(64 * 1.1) / 160, rtol=1e-6)


def test_eval_transform_is_deterministic_and_keeps_native_gt():
    f = plane_frame(120, 160)
    a, b = eval_transform(f, 48, 64), eval_transform(f, 48, 64)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert a.rgb.shape == (48, 64, 3) and a.depth is f.depth
    np.testing.assert_allclose(a.K[0, 0], 50.0 * 64 / 160)

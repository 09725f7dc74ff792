"""cream.video.geometry on the synthetic world's ground truth: warping frame t+1 into t with the true
depth and pose reproduces frame t on the visible pixels; a wrong depth scale, an inverted pose or the
world-to-camera reading of a camera-to-world pose raises the error (the conventions are pinned); the kornia
reference path gives the same warp; hand-worked pixel shifts."""

from __future__ import annotations

import math
from functools import cache

import pytest
import torch

from cream.data.render import render_frames
from cream.data.synthetic import WorldSpec, build_scene, intrinsics
from cream.video.geometry import (
    backproject,
    pose_vec_to_matrix,
    project,
    relative_pose,
    transform,
    warp,
    warp_fast,
    warp_kornia,
)
from cream.video.photometric import photometric_error

SPEC = WorldSpec(height=96, width=128, fps=10.0)  # 10 fps: about 7 cm between the two frames of scene 0
FRAME = 10


@cache
def pair() -> dict[str, torch.Tensor]:
    """Frames FRAME (target) and FRAME + 1 (source) of train scene 0: images, depths, K, T_wc."""
    world, poses, _ = build_scene(SPEC, "train", 0)
    K = intrinsics(SPEC)
    rgb, depth, _ = render_frames(world, K, poses[FRAME : FRAME + 2], SPEC.height, SPEC.width)
    return {
        "image": torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255,
        "depth": torch.from_numpy(depth)[:, None],
        "K": torch.from_numpy(K)[None],
        "T_wc": torch.from_numpy(poses[FRAME : FRAME + 2]).float(),
    }


def true_pose() -> torch.Tensor:
    p = pair()
    return relative_pose(p["T_wc"][0], p["T_wc"][1])[None]  # inv(T_wc_source) @ T_wc_target


def visible() -> torch.Tensor:
    """Target pixels seen by the source: inside its image, and not occluded (the source's own depth where the
    point lands agrees with the point's depth in the source camera within 3 %)."""
    p, T = pair(), true_pose()
    _, z = project(transform(T, backproject(p["depth"][:1], p["K"])), p["K"])
    source_depth, valid = warp(p["depth"][1:], p["depth"][:1], T, p["K"])
    return valid & ((source_depth - z).abs() < 0.03 * z)


def error(T: torch.Tensor, depth_scale: float = 1.0) -> float:
    p = pair()
    warped, _ = warp(p["image"][1:], depth_scale * p["depth"][:1], T, p["K"])
    return float(photometric_error(warped, p["image"][:1])[visible()].mean())


def test_the_true_depth_and_pose_reproduce_the_target_frame():
    p = pair()
    assert float(visible().float().mean()) > 0.9
    gt = error(true_pose())
    unwarped = float(photometric_error(p["image"][1:], p["image"][:1])[visible()].mean())
    assert gt < 0.04  # measured 0.027 (bilinear resampling of a 128x96 render)
    assert gt < 0.25 * unwarped


def test_a_wrong_depth_scale_raises_the_error():
    gt = error(true_pose())
    assert error(true_pose(), 2.0) > 1.8 * gt  # measured 0.066 against 0.027
    assert error(true_pose(), 0.5) > 2.5 * gt


def test_the_pose_convention_is_pinned():
    """T_target_to_source = inv(T_wc_source) @ T_wc_target; its inverse (source to target), the product
    that reads T_wc as world-to-camera (T_wc_source @ inv(T_wc_target)) and a transposed rotation are far
    worse."""
    p = pair()
    gt = error(true_pose())
    inverted = relative_pose(p["T_wc"][1], p["T_wc"][0])[None]
    as_world_to_camera = (p["T_wc"][1] @ torch.linalg.inv(p["T_wc"][0]))[None]
    transposed = true_pose().clone()
    transposed[:, :3, :3] = transposed[:, :3, :3].transpose(1, 2)  # the rotation read column for row
    assert error(inverted) > 4 * gt
    assert error(as_world_to_camera) > 4 * gt
    assert error(transposed) > 3 * gt
    assert torch.allclose(inverted @ true_pose(), torch.eye(4)[None], atol=1e-5)


def test_the_synthetic_poses_are_camera_to_world_in_opencv_axes():
    """The columns of R are the camera axes in the z-up world: the camera's y (down) points down; a point on
    the optical axis at the true depth of the centre pixel lands on the surface seen there."""
    p = pair()
    R = p["T_wc"][0, :3, :3]
    assert float(R[2, 1]) < -0.8  # camera y in the world: mostly -z
    assert abs(float(torch.linalg.det(R)) - 1) < 1e-5
    points = backproject(p["depth"][:1], p["K"])
    assert torch.allclose(points[0, 2], p["depth"][0, 0])  # depth is camera z


def test_the_kornia_reference_path_gives_the_same_warp():
    p = pair()
    T = true_pose()
    a, mask_a = warp_fast(p["image"][1:], p["depth"][:1], T, p["K"])
    b, mask_b = warp_kornia(p["image"][1:], p["depth"][:1], T, p["K"])
    assert torch.allclose(a, b, atol=1e-3)
    assert int((mask_a != mask_b).sum()) <= 2  # rounding at the image border


def test_a_translation_shifts_the_image_by_f_t_over_z():
    """Depth 2 m, fx = 50: the target point (X, Y, 2) sits in the source camera at X + 0.12, i.e. 3 pixels to
    the right, so the warped image at u is the source at u + 3; the last 3 columns land outside."""
    h, w = 6, 10
    K = torch.tensor([[[50.0, 0, 4.5], [0, 50.0, 2.5], [0, 0, 1]]])
    source = torch.arange(w, dtype=torch.float32).repeat(1, 1, h, 1)
    T = pose_vec_to_matrix(torch.zeros(1, 3), torch.tensor([[0.12, 0.0, 0.0]]))
    warped, valid = warp(source, torch.full((1, 1, h, w), 2.0), T, K)
    assert torch.allclose(warped[0, 0, :, : w - 3], source[0, 0, :, 3:], atol=1e-4)
    assert valid[0, 0, :, : w - 3].all() and not valid[0, 0, :, w - 3 :].any()
    assert torch.allclose(warped[0, 0, :, w - 3 :], torch.full((h, 3), w - 1.0))  # border padding


def test_points_behind_the_source_camera_are_invalid():
    K = torch.tensor([[[10.0, 0, 1.5], [0, 10.0, 1.5], [0, 0, 1]]])
    T = pose_vec_to_matrix(torch.zeros(1, 3), torch.tensor([[0.0, 0.0, -3.0]]))
    _, valid = warp(torch.rand(1, 3, 4, 4), torch.ones(1, 1, 4, 4), T, K)
    assert not valid.any()


def test_backproject_and_project_are_inverse():
    K = torch.tensor([[[60.0, 0, 15.5], [0, 55.0, 11.5], [0, 0, 1]]]).repeat(2, 1, 1)
    depth = 1 + torch.rand(2, 1, 24, 32)
    uv, z = project(backproject(depth, K), K)
    v, u = torch.meshgrid(torch.arange(24.0), torch.arange(32.0), indexing="ij")
    assert torch.allclose(uv[:, 0], u.expand(2, -1, -1), atol=1e-3)
    assert torch.allclose(uv[:, 1], v.expand(2, -1, -1), atol=1e-3)
    assert torch.allclose(z, depth)


@pytest.mark.parametrize("angle", [0.0, 1e-4, 0.3])
def test_axis_angle_is_rodrigues_about_the_axis_and_has_finite_gradients(angle):
    aa = torch.tensor([[0.0, 0.0, angle]], requires_grad=True)
    T = pose_vec_to_matrix(aa, torch.tensor([[1.0, 2.0, 3.0]]))
    c, s = math.cos(angle), math.sin(angle)
    expected = torch.tensor([[c, -s, 0, 1], [s, c, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]])
    assert torch.allclose(T[0], expected, atol=1e-6)
    T.sum().backward()
    assert torch.isfinite(aa.grad).all()

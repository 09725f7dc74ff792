"""The geometry of view synthesis: back-projection, rigid motion, projection and the differentiable warp of a
source frame into the target view (Godard et al. 2019, "Digging into self-supervised monocular depth
estimation", Sec. 3).

Conventions (pinned by tests/test_video_geometry.py on the synthetic world's ground truth):
- Camera axes are OpenCV's: x right, y down, z forward. Depth is the metric camera z (not the ray length).
  Pixel centres sit at integer coordinates: pixel (u, v) is column u, row v; K = [[fx, 0, cx], [0, fy, cy],
  [0, 0, 1]].
- A pose between two frames is `T_target_to_source` (B, 4, 4): it maps a point in the target camera's frame
  into the source camera's frame, X_s = R X_t + t. From camera-to-world poses T_wc of each frame (the
  synthetic world, TUM groundtruth.txt and KITTI odometry poses all store T_wc):
  T_target_to_source = inv(T_wc_source) @ T_wc_target (`relative_pose`).
- The warp samples the source image at the pixels where the target's depth, moved by T_target_to_source,
  lands: bilinear, align_corners=True (so pixel centres are exact), border padding as monodepth2, and a
  validity mask of the target pixels that land in front of the source camera and inside its image's area.

Implementation: kornia 0.9.2's `kornia.geometry` pieces (depth_to_3d_v2, transform_points, project_points)
give the same grid as `warp_fast` below (`warp_kornia`, tested to agree), but
`kornia.geometry.depth.warp_frame_depth` pads with zeros and returns no mask, so both paths here sample with
torch's grid_sample themselves (border padding, align_corners=True). `warp` uses our own `warp_fast`, which
folds K R K^-1 and K t into one 3x3 matrix and one vector per pair, so a pixel costs one batched matrix
product instead of back-projection, transform and projection as separate passes over (B, H, W, 3) tensors.
Measured by benchmarks/bench_video_warp.py (320x240, batch 8, float32, median of 20, torch 2.13 CPU) on
this machine's AMD EPYC while other jobs shared its 2 cores (load average 7-13): one thread, forward kornia
91 ms, warp_fast 24 ms; forward + backward through depth and pose kornia 221 ms, warp_fast 121 ms. With two
threads the contention inflated both (kornia 532 / 1057 ms, warp_fast 88 / 381 ms), the order held in all
five runs (kornia 3.5-7x slower forward, 1.8-3.7x with the backward).
Axis-angle to rotation matrix is kornia's `axis_angle_to_rotation_matrix` (Rodrigues, with a Taylor branch
near zero, so a zero rotation has finite gradients).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

MIN_Z = 1e-3  # metres: a point nearer the source camera (or behind it) is not visible there


def pixel_grid(height: int, width: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """Homogeneous pixel coordinates (3, H*W): rows u (column), v (row), 1, pixel centres at integers."""
    v, u = torch.meshgrid(
        torch.arange(height, device=device, dtype=dtype),
        torch.arange(width, device=device, dtype=dtype),
        indexing="ij",
    )
    return torch.stack([u.reshape(-1), v.reshape(-1), torch.ones(height * width, device=device, dtype=dtype)])


def backproject(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame points (B, 3, H, W) of a depth map (B, 1, H, W): X = depth * K^-1 (u, v, 1)."""
    b, _, h, w = depth.shape
    rays = torch.linalg.inv(K) @ pixel_grid(h, w, depth.device, depth.dtype)  # (B, 3, H*W)
    return (rays * depth.reshape(b, 1, h * w)).reshape(b, 3, h, w)


def transform(T: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Points (B, 3, H, W) moved by the 4x4 T (B, 4, 4): R X + t."""
    b, _, h, w = points.shape
    moved = T[:, :3, :3] @ points.reshape(b, 3, h * w) + T[:, :3, 3:]
    return moved.reshape(b, 3, h, w)


def project(points: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel coordinates (B, 2, H, W) of camera-frame points (B, 3, H, W), and their z (B, 1, H, W). Points
    with z below MIN_Z are divided by MIN_Z (finite; `warp` marks them invalid)."""
    b, _, h, w = points.shape
    hom = K @ points.reshape(b, 3, h * w)
    z = hom[:, 2:3]
    uv = hom[:, :2] / z.clamp(min=MIN_Z)
    return uv.reshape(b, 2, h, w), z.reshape(b, 1, h, w)


def relative_pose(T_wc_target: torch.Tensor, T_wc_source: torch.Tensor) -> torch.Tensor:
    """T_target_to_source = inv(T_wc_source) @ T_wc_target from two camera-to-world poses (..., 4, 4)."""
    return torch.linalg.inv(T_wc_source) @ T_wc_target


def pose_vec_to_matrix(axis_angle: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """The 4x4 [R(axis_angle) | translation] (B, 4, 4) of 6-DoF parameters (B, 3) and (B, 3): X' = R X + t."""
    from kornia.geometry.conversions import axis_angle_to_rotation_matrix  # kornia: on first use (0.2 s)

    T = torch.eye(4, dtype=axis_angle.dtype, device=axis_angle.device).repeat(len(axis_angle), 1, 1)
    T[:, :3, :3] = axis_angle_to_rotation_matrix(axis_angle)
    T[:, :3, 3] = translation
    return T


def _sample(source: torch.Tensor, uv: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear border-padded samples of source (B, C, H, W) at pixel coordinates uv (B, H, W, 2), and the
    mask (B, 1, H, W) of those in front of the camera and inside the image's area, [-0.5, W - 0.5] x
    [-0.5, H - 0.5] (the pixels' squares, so rounding at a border pixel's centre does not drop it)."""
    from kornia.geometry.conversions import normalize_pixel_coordinates

    h, w = source.shape[-2:]
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5) & (z[:, 0] > MIN_Z)
    grid = normalize_pixel_coordinates(uv, h, w)
    warped = F.grid_sample(source, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return warped, inside[:, None]


def warp_kornia(
    source: torch.Tensor, depth: torch.Tensor, T_target_to_source: torch.Tensor, K: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """`warp` built from kornia.geometry's back-projection, transform and projection (the reference path)."""
    from kornia.geometry.camera.perspective import project_points
    from kornia.geometry.depth import depth_to_3d_v2
    from kornia.geometry.linalg import transform_points

    b, _, h, w = depth.shape
    points = depth_to_3d_v2(depth[:, 0], K).reshape(b, h * w, 3)
    moved = transform_points(T_target_to_source, points)  # (B, H*W, 3): one 4x4 per batch element
    uv = project_points(moved, K[:, None]).reshape(b, h, w, 2)
    return _sample(source, uv, moved[..., 2].reshape(b, 1, h, w))


def warp_fast(
    source: torch.Tensor, depth: torch.Tensor, T_target_to_source: torch.Tensor, K: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """`warp` with K R K^-1 and K t folded: hom = depth * (K R K^-1) p + K t, one matrix product per pair."""
    b, _, h, w = depth.shape
    R, t = T_target_to_source[:, :3, :3], T_target_to_source[:, :3, 3:]
    M = K @ R @ torch.linalg.inv(K)
    hom = (M @ pixel_grid(h, w, depth.device, depth.dtype)) * depth.reshape(b, 1, h * w) + K @ t
    z = hom[:, 2:3]
    uv = (hom[:, :2] / z.clamp(min=MIN_Z)).transpose(1, 2).reshape(b, h, w, 2)
    return _sample(source, uv, z.reshape(b, 1, h, w))


def warp(
    source: torch.Tensor, depth: torch.Tensor, T_target_to_source: torch.Tensor, K: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The source image (B, C, H, W) seen from the target view, and the validity mask (B, 1, H, W, bool).

    depth (B, 1, H, W) is the target frame's; T_target_to_source (B, 4, 4) maps target-camera points into the
    source camera; K (B, 3, 3) is shared by both frames (pixels of this resolution). Differentiable in source,
    depth and the pose.
    """
    return warp_fast(source, depth, T_target_to_source, K)

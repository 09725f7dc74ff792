"""cream.video.photometric: monodepth2's SSIM + L1 error (kornia's formula with its Gaussian window swapped
for a uniform 3x3 one), the minimum over sources, auto-masking (a static pair is masked whole), the
smoothness term, and the whole loss on the synthetic world: finite, with gradients to depth and pose."""

from __future__ import annotations

from functools import cache

import pytest
import torch
from kornia.filters import filter2d_separable, get_gaussian_kernel1d
from kornia.losses import ssim_loss

from cream.data.render import render_frames
from cream.data.synthetic import WorldSpec, build_scene, intrinsics
from cream.video.geometry import pose_vec_to_matrix, relative_pose
from cream.video.photometric import (
    min_reprojection,
    photometric_error,
    smoothness,
    ssim_dissimilarity,
    video_loss,
)

SPEC = WorldSpec(height=96, width=128, fps=10.0)  # the pair of tests/test_video_geometry.py


@cache
def pair() -> dict[str, torch.Tensor]:
    """Frames 10 (target) and 11 (source) of train scene 0: images, depths, K, T_wc."""
    world, poses, _ = build_scene(SPEC, "train", 0)
    K = intrinsics(SPEC)
    rgb, depth, _ = render_frames(world, K, poses[10:12], SPEC.height, SPEC.width)
    return {
        "image": torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255,
        "depth": torch.from_numpy(depth)[:, None],
        "K": torch.from_numpy(K)[None],
        "T_wc": torch.from_numpy(poses[10:12]).float(),
    }


def images(n: int = 2, h: int = 12, w: int = 16, seed: int = 0) -> torch.Tensor:
    return torch.rand(n, 3, h, w, generator=torch.Generator().manual_seed(seed))


def test_ssim_is_kornias_formula_with_a_uniform_3x3_window():
    a, b = images(seed=0), images(seed=1)
    kernel = get_gaussian_kernel1d(3, 1.5)
    gaussian = ssim_dissimilarity(a, b, window=lambda x: filter2d_separable(x, kernel, kernel, "reflect"))
    assert torch.allclose(gaussian, ssim_loss(a, b, 3, eps=0.0, reduction="none"), atol=1e-5)
    box = ssim_dissimilarity(a, b)
    assert not torch.allclose(box, gaussian, atol=1e-3)  # kornia's window is not monodepth2's
    # one interior pixel by hand: the plain 3x3 means
    pa, pb = a[0, 0, 4:7, 5:8], b[0, 0, 4:7, 5:8]
    ma, mb = pa.mean(), pb.mean()
    va, vb = (pa * pa).mean() - ma**2, (pb * pb).mean() - mb**2
    cov = (pa * pb).mean() - ma * mb
    s = (2 * ma * mb + 1e-4) * (2 * cov + 9e-4) / ((ma**2 + mb**2 + 1e-4) * (va + vb + 9e-4))
    assert torch.isclose(box[0, 0, 5, 6], ((1 - s) / 2).clamp(0, 1), atol=1e-5)


def test_photometric_error_weights_ssim_and_l1():
    a = images()
    assert torch.equal(photometric_error(a, a), torch.zeros(2, 1, 12, 16))
    b = a + 0.1  # SSIM is nearly blind to a constant offset: the error is mostly 0.15 * L1
    err = photometric_error(a, b)
    assert err.shape == (2, 1, 12, 16)
    expected = 0.85 * ssim_dissimilarity(a, b).mean(1, keepdim=True) + 0.15 * 0.1
    assert torch.allclose(err, expected, atol=1e-5)


def test_the_minimum_over_sources_ignores_a_source_out_of_view_and_masks_ties():
    target = images(1)
    good, bad = target + 0.01, images(1, seed=5)
    warped = torch.stack([good, bad], 1)
    sources = torch.stack([bad, bad], 1)  # unwarped: far from the target, so warping pays
    valid = torch.ones(1, 2, 1, 12, 16, dtype=torch.bool)
    out = min_reprojection(target, warped, valid, sources)
    assert torch.allclose(out["error"], photometric_error(good, target))
    assert out["mask"].all()
    valid[:, 0] = False  # the good source out of view: only the bad one is left
    out = min_reprojection(target, warped, valid, sources)
    assert torch.allclose(out["error"], photometric_error(bad, target))
    assert not out["mask"].any()  # the warped error is not lower than the identity error: masked


def test_a_static_pair_is_fully_auto_masked():
    """The same frame twice: whatever the depth and pose (the identity, or a pose net's small motion), no
    pixel is better warped than unwarped, so none counts and the photometric term is 0."""
    p = pair()
    target = p["image"][:1]
    sources = torch.stack([target, target], 1)
    depth = p["depth"][:1]
    out = video_loss(target, sources, depth, torch.eye(4).repeat(1, 2, 1, 1), p["K"])
    assert float(out["automask_share"]) == 1.0
    assert float(out["photometric"]) == 0.0
    small = pose_vec_to_matrix(torch.full((2, 3), 1e-2), torch.zeros(2, 3)).reshape(1, 2, 4, 4)
    out = video_loss(target, sources, depth, small, p["K"])
    assert float(out["out_of_view_share"]) > 0  # a few border pixels rotate out of the image
    assert float(out["automask_share"] + out["out_of_view_share"]) == pytest.approx(1.0, abs=1e-6)
    assert float(out["photometric"]) == 0.0


def test_the_true_pose_counts_most_pixels_and_a_wrong_one_costs_more():
    p = pair()
    T = relative_pose(p["T_wc"][0], p["T_wc"][1])[None, None]
    target, sources = p["image"][:1], p["image"][None, 1:]
    gen = torch.Generator().manual_seed(0)
    right = video_loss(target, sources, p["depth"][:1], T, p["K"], generator=gen)
    assert float(right["automask_share"]) < 0.3
    assert float(right["out_of_view_share"]) < 0.1
    wrong = video_loss(target, sources, p["depth"][:1], torch.linalg.inv(T), p["K"], generator=gen)
    assert float(wrong["automask_share"]) > float(right["automask_share"])
    assert float(wrong["photometric"]) > float(right["photometric"])


def test_the_loss_is_finite_with_gradients_to_depth_and_pose():
    p = pair()
    target, sources = p["image"][:1], p["image"][None, 1:].repeat(1, 2, 1, 1, 1)
    depth = (p["depth"][:1] * 1.1).requires_grad_()
    pose = torch.tensor([[0.01, -0.02, 0.005, 0.03, 0.0, 0.05], [0.0, 0.01, 0.0, -0.02, 0.01, -0.05]])
    pose.requires_grad_()
    T = pose_vec_to_matrix(pose[:, :3], pose[:, 3:]).reshape(1, 2, 4, 4)
    out = video_loss(target, sources, depth, T, p["K"], smoothness_weight=1e-3)
    assert set(out) == {"loss", "photometric", "smoothness", "automask_share", "out_of_view_share"}
    assert all(torch.isfinite(v) for v in out.values())
    assert torch.isclose(out["loss"], out["photometric"] + 1e-3 * out["smoothness"])
    out["loss"].backward()
    assert torch.isfinite(depth.grad).all() and depth.grad.abs().sum() > 0
    assert torch.isfinite(pose.grad).all() and (pose.grad.abs().sum(1) > 0).all()


def test_smoothness_is_edge_aware_and_of_the_mean_normalised_inverse_depth():
    image = images(1)
    flat = torch.full((1, 1, 12, 16), 3.0)
    assert float(smoothness(flat, image)) == pytest.approx(0.0, abs=1e-7)
    depth = 1 + torch.rand(1, 1, 12, 16, generator=torch.Generator().manual_seed(2))
    assert float(smoothness(2 * depth, image)) == pytest.approx(float(smoothness(depth, image)), rel=1e-5)
    plain = torch.zeros_like(image)  # no image edges: the full penalty; edges everywhere lower it
    assert float(smoothness(depth, plain)) > float(smoothness(depth, image))


def test_a_batch_is_its_samples_side_by_side():
    """Sample 0 the true pair, sample 1 a static pair: the batch's shares are the mean of the two alone, so
    depth, pose and K line up with their own sample and source."""
    p = pair()
    T = relative_pose(p["T_wc"][0], p["T_wc"][1])[None, None]
    target, depth = p["image"][:1], p["depth"][:1]
    moving = dict(target=target, sources=p["image"][None, 1:], depth=depth, T_target_to_source=T)
    static = dict(
        target=target, sources=target[None], depth=depth, T_target_to_source=torch.eye(4)[None, None]
    )
    alone = [video_loss(**x, K=p["K"], generator=torch.Generator().manual_seed(0)) for x in (moving, static)]
    both = video_loss(
        **{k: torch.cat([moving[k], static[k]]) for k in moving},
        K=p["K"].repeat(2, 1, 1),
        generator=torch.Generator().manual_seed(0),
    )
    for key in ("photometric", "automask_share", "out_of_view_share"):
        assert float(both[key]) == pytest.approx((float(alone[0][key]) + float(alone[1][key])) / 2, abs=1e-4)
    assert float(alone[1]["automask_share"]) == 1.0 and float(alone[0]["automask_share"]) < 0.3

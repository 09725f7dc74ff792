"""The self-supervised loss of monodepth2 (Godard et al. 2019, Sec. 3.1-3.3), written from the paper.

- Photometric error per pixel: pe(a, b) = 0.85 (1 - SSIM(a, b)) / 2 + 0.15 |a - b|, both terms averaged
  over the colour channels. SSIM here is monodepth2's: means, variances and covariance over a uniform 3x3
  window with reflection padding, c1 = 0.01^2, c2 = 0.03^2, and (1 - SSIM) / 2 clamped to [0, 1]. kornia's
  `metrics.ssim` / `losses.ssim_loss` have the same constants and the same clamped (1 - SSIM) / 2, but their
  window is a sampled Gaussian (sigma 1.5 whatever the size: taps 0.32, 0.36, 0.32 at size 3) and an eps in
  the denominator, so they are not this definition; `ssim_dissimilarity` is our own (tested against kornia
  with a Gaussian swapped in: tests/test_video_photometric.py).
- Per-pixel minimum over the source frames of the warped error (occlusions: a pixel hidden in one source is
  usually seen in another). A source's pixels that land outside its image (the warp's validity mask) take no
  part in its minimum; a pixel out of view in every source is not counted.
- Auto-masking: a pixel counts only where the minimum warped error is strictly lower than the minimum
  unwarped (identity) error over the sources: a static camera, or an object moving with it, is left out.
  monodepth2's code adds N(0, 1e-5^2) noise to the identity error to break ties; here the noise is
  -|N(0, 1)| * 1e-5, so a tie goes to the identity (a pixel counts only if warping makes it better) and a
  static pair is masked whole rather than at random half.
- Edge-aware smoothness of the mean-normalised inverse depth d* = d / mean(d) (per image):
  |dx d*| exp(-|dx I|) + |dy d*| exp(-|dy I|), each term averaged over its differences, the image gradient
  averaged over the channels: kornia's `losses.inverse_depth_smoothness_loss` is this form, given d*.
- The loss: mean over all pixels of mask * minimum warped error, plus `smoothness` (1e-3) times the
  smoothness term. One scale (monodepth2 averages four decoder scales; a student here has one output).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from cream.video.geometry import warp

SSIM_WEIGHT = 0.85
C1, C2 = 0.01**2, 0.03**2
TIE_NOISE = 1e-5
OUT_OF_VIEW = 1e3  # a warped error above any real one (pe <= 1 for images in [0, 1])


def _box3(x: torch.Tensor) -> torch.Tensor:
    return F.avg_pool2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), 3, stride=1)


def ssim_dissimilarity(a: torch.Tensor, b: torch.Tensor, window=_box3) -> torch.Tensor:
    """(1 - SSIM) / 2 clamped to [0, 1], per pixel and channel (B, C, H, W), over a 3x3 window."""
    mu_a, mu_b = window(a), window(b)
    var_a = window(a * a) - mu_a * mu_a
    var_b = window(b * b) - mu_b * mu_b
    cov = window(a * b) - mu_a * mu_b
    num = (2 * mu_a * mu_b + C1) * (2 * cov + C2)
    den = (mu_a * mu_a + mu_b * mu_b + C1) * (var_a + var_b + C2)
    return ((1 - num / den) / 2).clamp(0, 1)


def photometric_error(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """pe(a, b) = 0.85 (1 - SSIM) / 2 + 0.15 L1, averaged over channels: (B, 1, H, W)."""
    ssim = ssim_dissimilarity(a, b).mean(1, keepdim=True)
    l1 = (a - b).abs().mean(1, keepdim=True)
    return SSIM_WEIGHT * ssim + (1 - SSIM_WEIGHT) * l1


def smoothness(depth: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Edge-aware smoothness of the mean-normalised inverse depth of depth (B, 1, H, W), weighted by image."""
    from kornia.losses import inverse_depth_smoothness_loss  # kornia: on first use (0.2 s at start-up)

    inv = 1 / depth.clamp(min=1e-6)
    inv = inv / inv.mean(dim=(2, 3), keepdim=True).clamp(min=1e-7)
    return inverse_depth_smoothness_loss(inv, image.to(inv.dtype))


def min_reprojection(
    target: torch.Tensor, warped: torch.Tensor, valid: torch.Tensor, sources: torch.Tensor, generator=None
) -> dict[str, torch.Tensor]:
    """The auto-masked per-pixel minimum over the S sources. target (B, 3, H, W); warped and sources
    (B, S, 3, H, W); valid (B, S, 1, H, W). Returns `error` (B, 1, H, W: the minimum warped error),
    `mask` (B, 1, H, W, bool: the pixels that count), `identity` (B, 1, H, W)."""
    s = warped.shape[1]
    reproj = torch.stack([photometric_error(warped[:, i], target) for i in range(s)], 1)
    reproj = torch.where(valid, reproj, torch.full_like(reproj, OUT_OF_VIEW))
    with torch.no_grad():
        identity = torch.stack([photometric_error(sources[:, i], target) for i in range(s)], 1).amin(1)
        noise = torch.randn(identity.shape, generator=generator, device=identity.device, dtype=identity.dtype)
        identity = identity - TIE_NOISE * noise.abs()
    error = reproj.amin(1)
    return {"error": error, "mask": error < identity, "identity": identity}


def video_loss(
    target: torch.Tensor,
    sources: torch.Tensor,
    depth: torch.Tensor,
    T_target_to_source: torch.Tensor,
    K: torch.Tensor,
    smoothness_weight: float = 1e-3,
    generator: torch.Generator | None = None,
) -> dict[str, torch.Tensor]:
    """monodepth2's loss of a target frame against S source frames.

    target (B, 3, H, W) and sources (B, S, 3, H, W) in [0, 1]; depth (B, 1, H, W) the target's, metric or
    up to scale; T_target_to_source (B, S, 4, 4) maps target-camera points into each source camera;
    K (B, 3, 3) in this resolution's pixels. Returns a dict: `loss` (the total, differentiable),
    `photometric` (mean over all pixels of mask * minimum warped error), `smoothness` (unweighted), and for
    reporting (no gradient) `automask_share` (the share of all pixels that are in view of a source but
    auto-masked: the identity error is not higher) and `out_of_view_share` (the share outside every
    source's image); the rest count.
    """
    b, s = sources.shape[:2]
    flat = sources.flatten(0, 1)
    rep = b * s
    warped, valid = warp(
        flat,
        depth.repeat_interleave(s, 0),
        T_target_to_source.reshape(rep, 4, 4),
        K.repeat_interleave(s, 0),
    )
    warped = warped.reshape(sources.shape)
    valid = valid.reshape(b, s, *valid.shape[1:])
    parts = min_reprojection(target, warped, valid, sources, generator)
    mask, in_view = parts["mask"], valid.any(1)
    photometric = torch.where(mask, parts["error"], torch.zeros_like(parts["error"])).mean()
    smooth = smoothness(depth, target)
    return {
        "loss": photometric + smoothness_weight * smooth,
        "photometric": photometric,
        "smoothness": smooth,
        "automask_share": (in_view & ~mask).float().mean().detach(),
        "out_of_view_share": (~in_view).float().mean().detach(),
    }

"""Depth metrics against hand-worked values and an independent numpy reference."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

from cream.metrics import METRIC_KEYS, DepthMetrics, compute_depth_metrics, crop_mask, format_metrics
from helpers.metrics import reference_metrics

GARG = (0.40810811, 0.99189189, 0.03594771, 0.96405229)


def ref_batch(pred, gt, mask, min_depth=1e-3, max_depth=10.0, averaging="image") -> np.ndarray:
    if averaging == "image":
        per_image = [
            reference_metrics(p[m], g[m], min_depth, max_depth)
            for p, g, m in zip(pred, gt, mask, strict=True)
        ]
        return np.mean(per_image, axis=0)
    return reference_metrics(pred[mask], gt[mask], min_depth, max_depth)


def as_array(d: dict) -> np.ndarray:
    return np.array([float(d[k]) for k in METRIC_KEYS])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def test_hand_computed_2x2():
    gt = np.array([[1.0, 2.0], [4.0, 5.0]])
    pred = np.array([[1.0, 1.0], [5.0, 5.0]])
    m = compute_depth_metrics(pred, gt)
    assert list(m) == list(METRIC_KEYS) and all(isinstance(v, float) for v in m.values())
    # residuals 0, -1, 1, 0: |r|/gt = 0, .5, .25, 0 ; r^2/gt = 0, .5, .25, 0 ; ratios 1, 2, 1.25, 1
    assert m["abs_rel"] == pytest.approx(0.75 / 4)
    assert m["sq_rel"] == pytest.approx(0.75 / 4)
    assert m["rmse"] == pytest.approx(math.sqrt(2 / 4))
    assert m["rmse_log"] == pytest.approx(math.sqrt((math.log(2) ** 2 + math.log(1.25) ** 2) / 4))
    assert m["log10"] == pytest.approx((math.log10(2) + math.log10(1.25)) / 4)
    assert m["delta1"] == pytest.approx(2 / 4)  # 1.25 is not < 1.25
    assert m["delta2"] == pytest.approx(3 / 4)  # 2 >= 1.5625
    assert m["delta3"] == pytest.approx(3 / 4)  # 2 >= 1.953125


def test_caps_mask_and_clipping():
    gt = np.array([[0.0, 2.0], [np.nan, 20.0]])  # only 2.0 is inside (1e-3, 10)
    pred = np.array([[9.0, 30.0], [1.0, 1.0]])  # 30 is clipped to 10
    m = compute_depth_metrics(pred, gt)
    assert m["abs_rel"] == pytest.approx(8 / 2)
    assert m["rmse"] == pytest.approx(8.0)
    valid = np.array([[True, False], [True, True]])  # removes the only cap-valid pixel
    with pytest.warns(UserWarning, match="no valid ground-truth pixel in any of the 1 image.*NaN"):
        m = compute_depth_metrics(pred, gt, valid=valid)
    assert all(math.isnan(v) for v in m.values())


def test_against_reference_random(rng):
    gt = rng.uniform(0.5, 12.0, (3, 6, 8))
    gt[0, 0, :3] = 0.0
    gt[1, 2, 2] = np.inf
    pred = rng.uniform(-1.0, 13.0, (3, 6, 8))
    valid = rng.random((3, 6, 8)) > 0.2
    mask = valid & np.isfinite(gt) & (gt > 1e-3) & (gt < 10.0)
    for averaging in ("image", "pixel"):
        got = as_array(compute_depth_metrics(pred, gt, valid=valid, averaging=averaging))
        np.testing.assert_allclose(got, ref_batch(pred, gt, mask, averaging=averaging), rtol=1e-10)


def test_image_vs_pixel_averaging_differ():
    gt = np.array([[[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, 1.0]]])
    pred = gt.copy()
    pred[0, 0, 0] = 2.0  # image 0 has 4 pixels, one wrong
    valid = np.ones_like(gt, dtype=bool)
    valid[1] = [[True, False], [False, False]]  # image 1 has a single, perfect pixel
    img = compute_depth_metrics(pred, gt, valid=valid, averaging="image")
    pix = compute_depth_metrics(pred, gt, valid=valid, averaging="pixel")
    assert img["abs_rel"] == pytest.approx((0.25 + 0.0) / 2)
    assert pix["abs_rel"] == pytest.approx(1 / 5)
    # rmse: sqrt per image then averaged vs sqrt of pooled mean
    assert img["rmse"] == pytest.approx((math.sqrt(0.25) + 0.0) / 2)
    assert pix["rmse"] == pytest.approx(math.sqrt(1 / 5))


def test_partially_invalid_batch_excludes_image():
    gt = np.ones((3, 2, 2))
    gt[1] = 0.0  # no valid pixel
    pred = np.full((3, 2, 2), 2.0)
    pred[2] = 1.0
    with pytest.warns(UserWarning, match="1 image"):
        m = compute_depth_metrics(pred, gt)
    assert m["abs_rel"] == pytest.approx(0.5)  # (1 + 0) / 2, not / 3


def test_no_warning_when_all_valid():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compute_depth_metrics(np.ones((2, 2)), np.ones((2, 2)))


def test_shapes_and_numpy_vs_torch(rng):
    gt = rng.uniform(0.5, 9.0, (2, 5, 7))
    pred = rng.uniform(0.5, 9.0, (2, 5, 7))
    base = as_array(compute_depth_metrics(pred, gt))
    got_t = as_array(compute_depth_metrics(torch.from_numpy(pred).float(), torch.from_numpy(gt)))
    np.testing.assert_allclose(got_t, base, rtol=1e-6)
    got_4d = as_array(compute_depth_metrics(pred[:, None], gt[:, None], valid=np.ones((2, 1, 5, 7), bool)))
    np.testing.assert_allclose(got_4d, base, rtol=1e-12)
    single = as_array(compute_depth_metrics(pred[0], gt[0]))
    np.testing.assert_allclose(single, ref_batch(pred[:1], gt[:1], np.ones((1, 5, 7), bool)), rtol=1e-10)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="one channel"):
        compute_depth_metrics(np.ones((1, 3, 4, 4)), np.ones((1, 1, 4, 4)))
    with pytest.raises(ValueError, match="batch sizes"):
        compute_depth_metrics(np.ones((2, 4, 4)), np.ones((3, 4, 4)))
    with pytest.raises(ValueError, match="unknown averaging"):
        compute_depth_metrics(np.ones((4, 4)), np.ones((4, 4)), averaging="mean")


def test_crop_mask_pixel_and_fractional():
    m = crop_mask(480, 640, (45, 471, 41, 601))
    assert m.shape == (480, 640) and m.dtype == torch.bool
    assert int(m.sum()) == (471 - 45) * (601 - 41)
    assert m[45, 41] and not m[44, 41] and not m[471, 41] and m[470, 600] and not m[470, 601]
    f = crop_mask(375, 1242, GARG, fractional=True)
    top, bottom, left, right = (
        int(GARG[0] * 375),
        int(GARG[1] * 375),
        int(GARG[2] * 1242),
        int(GARG[3] * 1242),
    )
    assert (top, bottom, left, right) == (153, 371, 44, 1197)
    expected = torch.zeros(375, 1242, dtype=torch.bool)
    expected[153:371, 44:1197] = True
    assert torch.equal(f, expected)
    assert bool(crop_mask(3, 4, None).all())


@pytest.mark.parametrize("crop", [(45, 471, 41, 601), (0, 10, -1, 5), (5, 5, 0, 4)])
def test_crop_outside_raises(crop):
    with pytest.raises(ValueError, match="outside"):
        crop_mask(240, 320, crop)


def test_crop_fractional_bad_raises():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        crop_mask(10, 10, (0.1, 1.5, 0.0, 1.0), fractional=True)


def test_crop_applied_in_metrics():
    gt = np.ones((4, 4))
    pred = np.ones((4, 4))
    pred[0, :] = 3.0  # errors only in row 0, which the crop removes
    assert compute_depth_metrics(pred, gt, crop=(1, 4, 0, 4))["abs_rel"] == 0.0
    # fractional: rows int(.25*4)=1 .. 4
    assert compute_depth_metrics(pred, gt, crop=(0.25, 1.0, 0.0, 1.0), crop_fractional=True)["rmse"] == 0.0
    assert compute_depth_metrics(pred, gt)["abs_rel"] == pytest.approx(0.5)


def test_pred_resized_to_gt_bilinear():
    pred = torch.tensor([[[[1.0, 3.0], [1.0, 3.0]]]])  # (1,1,2,2)
    gt = torch.full((1, 1, 2, 4), 2.0)
    # bilinear, align_corners=False, 2 -> 4 columns: 1, 1.5, 2.5, 3
    m = compute_depth_metrics(pred, gt)
    assert m["abs_rel"] == pytest.approx((0.5 + 0.25 + 0.25 + 0.5) / 4)
    metric = DepthMetrics()
    metric.update(pred, gt)
    assert float(metric.compute()["abs_rel"]) == pytest.approx(m["abs_rel"])


def test_median_scaling():
    gt = np.array([[2.0, 4.0], [6.0, 8.0]])
    pred = gt / 2
    assert compute_depth_metrics(pred, gt)["abs_rel"] == pytest.approx(0.5)
    m = compute_depth_metrics(pred, gt, median_scaling=True)
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12) and m["delta1"] == 1.0


def _batches(rng, n=3):
    out = []
    for _ in range(n):
        gt = torch.from_numpy(rng.uniform(0.2, 11.0, (2, 1, 6, 6)))
        pred = torch.from_numpy(rng.uniform(0.2, 11.0, (2, 1, 3, 3))).float()
        valid = torch.from_numpy(rng.random((2, 1, 6, 6)) > 0.3)
        out.append((pred, gt, valid))
    return out


@pytest.mark.parametrize("averaging", ["image", "pixel"])
def test_metric_accumulation_matches_one_call(rng, averaging):
    batches = _batches(rng)
    metric = DepthMetrics(averaging=averaging, crop=(1, 6, 0, 5))
    for b in batches:
        metric.update(*b)
    got = metric.compute()
    assert list(got) == list(METRIC_KEYS) and all(v.dtype == torch.float64 for v in got.values())
    cat = [torch.cat(parts) for parts in zip(*batches, strict=True)]
    want = compute_depth_metrics(*cat, averaging=averaging, crop=(1, 6, 0, 5))
    np.testing.assert_allclose(as_array(got), as_array(want), rtol=1e-12)
    one = DepthMetrics(averaging=averaging, crop=(1, 6, 0, 5))
    one.update(*cat)
    np.testing.assert_allclose(as_array(one.compute()), as_array(want), rtol=1e-12)


@pytest.mark.parametrize("averaging", ["image", "pixel"])
def test_metric_two_ranks_state_merge(rng, averaging):
    batches = _batches(rng, 4)
    full = DepthMetrics(averaging=averaging)
    rank0, rank1, manual = (DepthMetrics(averaging=averaging) for _ in range(3))
    for i, b in enumerate(batches):
        full.update(*b)
        (rank0 if i % 2 == 0 else rank1).update(*b)
    # What dist_reduce_fx="sum" does across ranks, by hand ...
    for name in manual._defaults:
        setattr(manual, name, getattr(rank0, name) + getattr(rank1, name))
    manual._update_count = 1
    # ... and through torchmetrics' own merge.
    rank0.merge_state(rank1)
    want = as_array(full.compute())
    np.testing.assert_allclose(as_array(manual.compute()), want, rtol=1e-12)
    np.testing.assert_allclose(as_array(rank0.compute()), want, rtol=1e-12)


def test_metric_states_are_float64_sums():
    for averaging in ("image", "pixel"):
        metric = DepthMetrics(averaging=averaging)
        assert set(metric._reductions) == set(metric._defaults)
        for name, default in metric._defaults.items():
            assert default.dtype == torch.float64, name
            assert metric._reductions[name] is not None


def test_metric_skipped_and_empty_warn():
    metric = DepthMetrics()
    gt = torch.ones(2, 1, 2, 2)
    gt[0] = 0.0
    metric.update(torch.full((2, 1, 2, 2), 2.0), gt)
    with pytest.warns(UserWarning, match="1 image"):
        assert float(metric.compute()["abs_rel"]) == pytest.approx(1.0)
    empty = DepthMetrics()
    empty.update(torch.ones(1, 1, 2, 2), torch.zeros(1, 1, 2, 2))
    with pytest.warns(UserWarning, match="any of the 1 image.*NaN"):
        out = empty.compute()
    never = DepthMetrics(averaging="pixel")
    with pytest.warns(UserWarning, match="NaN"), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*called before the ``update``")
        assert all(math.isnan(float(v)) for v in never.compute().values())
    assert all(math.isnan(float(v)) for v in out.values())


def test_format_metrics():
    s = format_metrics(dict.fromkeys(METRIC_KEYS, 0.5))
    assert s.startswith("abs_rel=0.5000") and "delta3=0.5000" in s

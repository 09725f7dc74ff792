"""The evaluation protocol object and the one rule for which pixels are scored."""

from __future__ import annotations

import numpy as np
import torch

from cream.data import build_datamodule
from cream.protocol import Protocol, in_caps, protocol_line, scored_mask


def test_in_caps_is_the_same_rule_for_numpy_and_torch():
    values = [0.0, 5e-4, 0.5, 9.99, 10.0, float("nan"), float("inf"), -float("inf")]
    want = [False, False, True, True, False, False, False, False]
    assert in_caps(np.array(values), 1e-3, 10.0).tolist() == want
    assert in_caps(torch.tensor(values), 1e-3, 10.0).tolist() == want


def test_scored_mask_is_caps_crop_and_valid():
    gt = torch.full((1, 4, 6), 2.0)
    gt[0, 0, 0] = float("nan")
    valid = torch.ones_like(gt, dtype=torch.bool)
    valid[0, 3, 5] = False
    mask = scored_mask(gt, valid, 1e-3, 10.0, (0, 3, 0, 6))
    assert mask.sum() == 6 * 3 - 1 and not mask[0, 0, 0] and not mask[0, 3].any()
    assert scored_mask(gt, None, 1e-3, 10.0, None).sum() == 23


def test_the_datamodule_builds_the_protocol_once_and_it_round_trips_to_json(make_cfg):
    dm = build_datamodule(make_cfg(["debug=fast"]).dataset)
    proto = dm.protocol("val", averaging="pixel", images=7)
    assert isinstance(proto, Protocol) and proto.metric_kwargs == dm.metric_kwargs
    written = proto.to_json()
    assert written["split"] == "val" and written["averaging"] == "pixel" and written["images"] == 7
    assert written["input_size"] == list(proto.input_size) and written["crop"] is None
    assert "images" not in dm.protocol().to_json()  # not counted: matches any count in a report
    assert proto.line() == protocol_line(written) and "synthetic val split, 7 images" in proto.line()

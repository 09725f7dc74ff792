"""Every transformers depth-estimation architecture as a teacher (issue 27), at the student's input shape.

A tiny random model of each registered architecture (tests/helpers/hf_tiny.py, save_pretrained, offline) runs
under the CReaM head at a non-square 48x64 input: its default hooked layer, the input it is resized to, head
fitting and one T and one TR run; a source that cannot take an input is one line naming the nearest it takes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from cream.errors import CreamError
from cream.models import build_network
from cream.models.hf_sources import HF_FEATURES, SourceShape
from cream.models.pretrained import PretrainedTeacher, module_teacher
from helpers.hf_tiny import save_tiny, tiny_configs
from helpers.trainer import fit, student_solver

transformers = pytest.importorskip("transformers")
REGISTERED = sorted(transformers.models.auto.modeling_auto.MODEL_FOR_DEPTH_ESTIMATION_MAPPING_NAMES)
# (source input for a 48x64 frame, what its own output is)
EXPECTED = {
    "chmv2": ((48, 64), "metric"),
    "depth_anything": ((56, 70), "relative"),
    "depth_pro": ((128, 128), "metric"),  # fixed: 4 tiles of its 32-pixel patch, square
    "dpt": ((64, 64), "relative"),  # a plain ViT neck: square
    "glpn": ((64, 64), "metric"),  # total stride 32
    "prompt_depth_anything": ((56, 70), "relative"),
    "tipsv2_dpt": ((56, 70), "metric"),
    "zoedepth": ((48, 64), "metric"),
}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> dict[str, Path]:
    return save_tiny(tmp_path_factory.mktemp("hf_archs"))


def test_every_registered_architecture_is_known_and_tested():
    """A depth architecture a later transformers registers fails here until it has a default layer, a tiny
    configuration and an expected input."""
    assert sorted(tiny_configs()) == REGISTERED
    assert sorted(HF_FEATURES) == REGISTERED and sorted(EXPECTED) == REGISTERED


@pytest.mark.parametrize("kind", REGISTERED)
def test_each_architecture_gives_the_head_s_tensor_at_a_non_square_input(kind, tiny):
    teacher = build_network({"arch": "hf", "path": str(tiny[kind])})
    assert isinstance(teacher, PretrainedTeacher)
    size, depth = EXPECTED[kind]
    assert teacher.source_size(48, 64) == size and teacher.shape.accepts(*size)
    assert teacher.record["model_type"] == kind and teacher.record["source_depth"] == depth
    x = torch.rand(2, 3, 48, 64)
    assert teacher.features(x).shape == (2, 64, 48, 64)
    teacher.train()
    teacher(x).mean().backward()  # the head learns, the source stays frozen
    assert teacher.solver.weight.grad is not None
    assert all(p.grad is None for p in teacher.source.parameters())


@pytest.mark.parametrize(
    ("shape", "h", "w", "want"),
    [
        (SourceShape(14), 48, 64, (56, 70)),
        (SourceShape(16, square=True), 120, 160, (160, 160)),
        (SourceShape(32), 120, 160, (128, 160)),
        (SourceShape(16, fixed=(1536, 1536)), 480, 640, (1536, 1536)),
    ],
)
def test_the_source_input_holds_the_frame_in_the_fewest_pixels_it_takes(shape, h, w, want):
    assert shape.size_for(h, w) == want and shape.accepts(*want)
    assert not shape.accepts(want[0] + 1, want[1])


@pytest.mark.parametrize(
    ("kind", "size", "needle"),
    [
        ("dpt", [48, 64], r"multiples of 16, square.*teacher.input_size=\[64, 64\]"),
        ("depth_pro", [64, 64], r"exactly 128x128.*teacher.input_size=\[128, 128\]"),
    ],
)
def test_an_input_size_the_source_cannot_take_is_one_line_with_the_fix(kind, size, needle, tiny):
    with pytest.raises(CreamError, match=needle):
        build_network({"arch": "hf", "path": str(tiny[kind]), "input_size": size})


SQUARE_ONLY = '''
from torch import nn


class SquareOnly(nn.Module):
    """A user's network that, like a plain ViT, takes square inputs only."""

    def __init__(self):
        super().__init__()
        self.body = nn.Conv2d(3, 4, 3, padding=1)

    def forward(self, x):
        if x.shape[-1] != x.shape[-2]:
            raise RuntimeError(f"shape {tuple(x.shape)} is invalid for this token grid")
        return self.body(x)
'''


def test_a_failure_inside_the_source_is_one_line_naming_it_the_size_and_the_nearest(tmp_path, monkeypatch):
    (tmp_path / "square_nets.py").write_text(SQUARE_ONLY)
    monkeypatch.syspath_prepend(str(tmp_path))
    teacher = module_teacher("square_nets.SquareOnly", "body", input_multiple=16)  # probe: 32x32, square
    with pytest.raises(CreamError) as err:
        teacher.features(torch.rand(1, 3, 48, 64))
    msg = str(err.value)
    assert "\n" not in msg and "square_nets.SquareOnly fails on a 48x64 input (RuntimeError: shape" in msg
    assert msg.endswith("the nearest it takes is 48x48: teacher.input_size=[48, 48]")


@pytest.mark.slow
@pytest.mark.parametrize("kind", REGISTERED)
def test_each_architecture_fits_its_head_then_teaches_t_and_tr(kind, tiny, tmp_path, data_dir):
    """Head fitting, then T+TR (a tensor stage, then the transplanted solver) for 2 batches a stage on the
    synthetic world at 48x64 (debug=fast); Depth Anything also through T, TR and KD alone, and into
    FastDepth by T+TR."""
    short = [f"+trainer.limit_{s}_batches=2" for s in ("train", "val", "test")]
    teacher = ["teacher=hf", f"teacher.path={tiny[kind]}", *short]
    head = fit(["regime=teacher_head", *teacher], tmp_path, data_dir, "head")
    head_file = Path(head["published_teacher"])
    saved = torch.load(head_file, weights_only=True)
    assert saved["info"]["source"] == str(tiny[kind].resolve()) and saved["info"]["model_type"] == kind
    assert head["pretrained_source"]["source_depth"] == EXPECTED[kind][1]
    regimes = ["t_tr"] + (["t", "tr", "kd"] if kind == "depth_anything" else [])
    for regime in regimes:
        extra = ["dataset.labelled_fraction=0.5"] if regime == "kd" else []  # kd: half the frames unlabelled
        result = fit([f"regime={regime}", *teacher, *extra], tmp_path, data_dir, regime)
        assert result["teacher"]["path"] == str(head_file) and np.isfinite(result["test"]["abs_rel"])
        assert result["pretrained_source"]["model_type"] == kind
        if regime in ("tr", "t_tr"):  # the transplanted solver is the fitted head's, frozen
            got = student_solver(tmp_path / regime)
            assert all(torch.equal(got[k], saved["state_dict"][f"solver.{k}"]) for k in ("weight", "bias"))
    if kind == "depth_anything":  # FastDepth reaches the head's solver through its adapter
        fit(["regime=t_tr", "model=fastdepth", *teacher], tmp_path, data_dir, "fastdepth")
        got = student_solver(tmp_path / "fastdepth")
        assert all(torch.equal(got[k], saved["state_dict"][f"solver.{k}"]) for k in ("weight", "bias"))


@pytest.mark.slow
def test_a_shape_the_source_cannot_take_is_one_line_and_exit_2_from_train_py(tiny, tmp_path, data_dir):
    from helpers.cli import run_cli

    args = [
        "train.py",
        "regime=tr",
        "teacher=hf",
        f"teacher.path={tiny['dpt']}",
        "teacher.input_size=[48,64]",
    ]
    proc = run_cli([*args, "debug=fast"], tmp_path, data_dir)
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert last.startswith(
        "error: teacher.input_size=[48, 64] is not an [H, W] the teacher takes (multiples of 16"
    )
    assert last.endswith("use teacher.input_size=[64, 64]")

"""Architecture tests: Table I row by row, output shapes, the shared interface, init, weight loading, MACs."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from cream.errors import CreamError
from cream.io import safe_load
from cream.models import DepthNet, Student, Teacher, build_network
from cream.models.stats import count_macs, count_parameters
from cream.runtime.checkpoint import build_from_files

torch.set_num_threads(1)  # the machine is shared; these are tiny forwards

# Table I, verbatim: (layer type, resolution in, resolution out, channels in, channels out), W x H.
TABLE_I = [
    ("Downsample (2x2)", "320x240", "160x120", 3, 16),
    ("Downsample (2x2)", "160x120", "80x60", 16, 64),
    ("Non-btl 1D (3x3)", "80x60", "80x60", 64, 64),
    ("Non-btl 1D (3x3)", "80x60", "80x60", 64, 64),
    ("Non-btl 1D (3x3)", "80x60", "80x60", 64, 64),
    ("Non-btl 1D (3x3)", "80x60", "80x60", 64, 64),
    ("Downsample (2x2)", "80x60", "40x30", 64, 128),
    ("Non-btl ND (3x5)", "40x30", "40x30", 128, 128),
    ("Non-btl ND (3x5)", "40x30", "40x30", 128, 128),
    ("Non-btl ND (3x7)", "40x30", "40x30", 128, 128),
    ("Deconv (4x4)", "40x30", "80x60", 128, 64),
    ("Non-btl 1D (3x3)", "80x60", "80x60", 64, 64),
    ("Deconv (4x4)", "80x60", "160x120", 64, 64),
    ("Non-btl 1D (3x3)", "160x120", "160x120", 64, 64),
    ("Deconv (4x4)", "160x120", "320x240", 64, 64),
    ("Conv 2D (3x3)", "320x240", "320x240", 64, 1),
]


def _wh(t: torch.Tensor) -> str:
    return f"{t.shape[-1]}x{t.shape[-2]}"


@pytest.fixture(scope="module")
def student() -> Student:
    torch.manual_seed(0)
    return Student().eval()


@pytest.fixture(scope="module")
def small_teacher() -> Teacher:
    torch.manual_seed(0)
    return Teacher(layers=(1, 1, 1, 1), width=16).eval()


def test_student_matches_table_i_row_by_row(student: Student) -> None:
    rows = student.table_rows()
    assert len(rows) == len(TABLE_I) == 16
    seen: list[tuple[str, str, str, int, int]] = []
    handles = [
        module.register_forward_hook(
            lambda m, args, out, label=label: seen.append(
                (label, _wh(args[0]), _wh(out), args[0].shape[1], out.shape[1])
            )
        )
        for label, module in rows
    ]
    with torch.no_grad():
        student(torch.rand(1, 3, 240, 320))
    for h in handles:
        h.remove()
    assert seen == TABLE_I


def test_student_size_matches_paper_scale(student: Student) -> None:
    assert 1.4e6 < count_parameters(student) < 1.5e6
    assert 4.8e9 < count_macs(student, 240, 320) < 5.2e9


@pytest.mark.slow  # full-size forward passes (more than 2 s on a 2-core AVX2 CPU)
@pytest.mark.parametrize("h,w", [(480, 640), (192, 640), (96, 320), (240, 320)])
def test_student_output_shapes(student: Student, h: int, w: int) -> None:
    with torch.no_grad():
        assert student(torch.rand(1, 3, h, w)).shape == (1, 1, h, w)


@pytest.mark.slow  # full-size forward passes (more than 2 s on a 2-core AVX2 CPU)
@pytest.mark.parametrize("h,w", [(240, 320), (120, 160)])
def test_teacher_shapes(small_teacher: Teacher, h: int, w: int) -> None:
    x = torch.rand(2, 3, h, w)
    with torch.no_grad():
        f = small_teacher.features(x)
        y = small_teacher(x)
    assert f.shape == (2, 64, h, w) and y.shape == (2, 1, h, w)
    assert f.min() >= 0  # the penultimate tensor is post-ReLU
    torch.testing.assert_close(y, small_teacher.solver(f))


def test_interface_and_solver_transplant(student: Student, small_teacher: Teacher) -> None:
    x = torch.rand(2, 3, 96, 128)
    for net in (student, small_teacher):
        assert isinstance(net, DepthNet) and net.feature_channels == 64
        assert isinstance(net.solver, nn.Conv2d)
        s = net.solver
        assert (s.in_channels, s.out_channels, s.kernel_size, s.padding) == (64, 1, (3, 3), (1, 1))
        with torch.no_grad():
            f = net.features(x)
            assert f.shape == (2, 64, 96, 128)
            torch.testing.assert_close(net(x), net.solver(f))
    fresh = Student()
    fresh.solver.load_state_dict(small_teacher.solver.state_dict())
    torch.testing.assert_close(fresh.solver.weight, small_teacher.solver.weight)


def test_normalisation_is_inside_and_configurable() -> None:
    net = Student(mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25))
    out = net.normalize(torch.full((1, 3, 8, 8), 0.75))
    torch.testing.assert_close(out, torch.ones_like(out))
    assert {"normalize.mean", "normalize.std"} <= set(net.state_dict())


@pytest.mark.parametrize("make", [Student, lambda: Teacher(layers=(1, 1, 1, 1), width=8)])
def test_rejects_sizes_not_divisible_by_8(make) -> None:
    with pytest.raises(ValueError, match="input height and width must be divisible by 8, got 250x333"):
        make()(torch.rand(1, 3, 250, 333))


def test_msra_init(student: Student) -> None:
    conv = student.encoder[7].conv2_v  # 5x1, 128 -> 128: 81920 weights, a tight std estimate
    assert conv.kernel_size == (5, 1)
    fan_out = conv.out_channels * 5
    assert conv.weight.std().item() == pytest.approx(math.sqrt(2 / fan_out), rel=0.03)
    assert conv.bias.abs().max() == 0
    assert student.solver.weight.std().item() == pytest.approx(math.sqrt(2 / (64 * 9)), rel=0.15)
    bn = student.encoder[0].bn
    assert torch.all(bn.weight == 1) and torch.all(bn.bias == 0)


def _torchvision_style_state(net: Teacher) -> dict[str, torch.Tensor]:
    # Same names as torchvision's resnet state_dict: the encoder's keys, perturbed, plus the classifier.
    state = {
        k: v.clone() + 0.5 if v.is_floating_point() else v.clone()
        for k, v in net.encoder.state_dict().items()
    }
    state["fc.weight"] = torch.zeros(10, net.encoder.channels[-1])
    state["fc.bias"] = torch.zeros(10)
    return state


def test_load_encoder_state_dict(tmp_path) -> None:
    net = Teacher(layers=(1, 1, 1, 1), width=8)
    state = _torchvision_style_state(net)
    for key in ("conv1.weight", "layer1.0.downsample.0.weight", "layer4.0.bn3.running_var"):
        assert key in state
    del state["bn1.num_batches_tracked"]  # old torchvision files lack these; must not count as missing
    path = tmp_path / "resnet.pth"
    torch.save(state, path)
    report = net.load_encoder_state_dict(safe_load(path))
    assert report.ignored == ["fc.weight", "fc.bias"] and not report.missing and not report.unexpected
    torch.testing.assert_close(net.encoder.layer2[0].conv2.weight, state["layer2.0.conv2.weight"])
    # The constructor argument does the same, the file read by cream.runtime (models never read files).
    built = build_from_files({"arch": "teacher", "layers": [1, 1, 1, 1], "width": 8, "encoder_weights": path})
    torch.testing.assert_close(built.encoder.conv1.weight, state["conv1.weight"])
    with pytest.raises(CreamError, match="cream.runtime reads weights files"):
        Teacher(layers=(1, 1, 1, 1), width=8, encoder_weights=path)


def test_load_encoder_reports_missing_and_unexpected() -> None:
    net = Teacher(layers=(1, 1, 1, 1), width=8)
    state = _torchvision_style_state(net)
    del state["layer3.0.conv1.weight"]
    state["layer9.0.conv1.weight"] = torch.zeros(1)
    report = net.load_encoder_state_dict(state)
    assert report.missing == ["layer3.0.conv1.weight"] and report.unexpected == ["layer9.0.conv1.weight"]


def test_load_encoder_shape_mismatch_names_key_and_shapes(tmp_path) -> None:
    net = Teacher(layers=(1, 1, 1, 1), width=8)
    state = _torchvision_style_state(net)
    state["layer2.0.conv2.weight"] = torch.zeros(3, 3, 3, 3)
    path = tmp_path / "bad.pth"
    torch.save(state, path)
    before = net.encoder.conv1.weight.clone()
    with pytest.raises(
        ValueError, match=r"'layer2\.0\.conv2\.weight'.*\(3, 3, 3, 3\).*\(16, 16, 3, 3\)"
    ) as err:
        net.load_encoder_state_dict(safe_load(path), where=f" in {path}")
    assert isinstance(err.value, CreamError)
    torch.testing.assert_close(net.encoder.conv1.weight, before)  # nothing copied on failure


def test_build_network() -> None:
    assert isinstance(build_network({"arch": "student", "dropout": 0.1}), Student)
    t = build_network({"arch": "teacher", "layers": [1, 1, 1, 1], "width": 16})
    assert isinstance(t, Teacher) and len(t.encoder.layer1) == 1
    with pytest.raises(
        ValueError, match=r"unknown network arch 'resnet' \(valid: fastdepth, hf, module, student, teacher\)"
    ):
        build_network({"arch": "resnet"})
    with pytest.raises(ValueError, match="bad options for arch 'student'"):
        build_network({"arch": "student", "widht": 3})


def test_count_macs_single_layers() -> None:
    conv = nn.Conv2d(3, 8, 3, stride=2, padding=1)
    assert count_macs(conv, 16, 20) == (8 * 8 * 10) * 3 * 3 * 3
    grouped = nn.Conv2d(4, 8, 3, padding=1, groups=2)
    assert count_macs(nn.Sequential(nn.Conv2d(3, 4, 1), grouped), 8, 8) == 4 * 3 * 64 + 8 * 64 * 2 * 9
    deconv = nn.Sequential(nn.Conv2d(3, 4, 1), nn.ConvTranspose2d(4, 6, 4, stride=2, padding=1))
    assert count_macs(deconv, 8, 8) == 4 * 3 * 64 + (4 * 64) * 6 * 4 * 4
    assert count_parameters(conv) == 8 * 3 * 9 + 8

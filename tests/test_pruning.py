"""Channel pruning of the student (issue 16, the mechanics): a step removes the chosen inner channels, the
pruned network keeps its output shape, its 64-channel solver input and export parity, and loads by widths."""

from __future__ import annotations

import pytest
import torch

from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import Student, build_network
from cream.models.pruning import blocks, prune_block
from cream.models.stats import count_macs, count_parameters

TABLE_I = [64] * 4 + [128] * 3 + [64] * 2


def trained_like(seed: int = 0) -> Student:
    """A student with non-trivial BN statistics, as after training (eval mode)."""
    torch.manual_seed(seed)
    net = Student()
    net.train()
    with torch.no_grad():
        for _ in range(2):
            net(torch.rand(2, 3, 48, 64))
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.weight.uniform_(0.1, 1.0)
    return net.eval()


def test_table_i_is_the_unpruned_widths():
    net = Student()
    assert net.widths == TABLE_I and [b.mid for b in blocks(net)] == TABLE_I
    assert abs(count_parameters(net) / 1e6 - 1.46) < 0.01  # Table I: 1.46 M


@pytest.mark.parametrize("index", [0, 5, 8])
def test_a_pruning_step_removes_the_chosen_channels_and_keeps_the_rest(index):
    net = trained_like()
    block = blocks(net)[index]
    with torch.no_grad():
        block.conv1_v.weight[3].zero_()  # the least important filter of tensor a
        block.bn1.weight[7] = 0.0  # and of tensor b
    pruned, kept = prune_block(net, index, 5)
    assert pruned.widths[index] == TABLE_I[index] - 5 and net.widths == TABLE_I  # a copy, the original intact
    assert 3 not in kept["a"] and 7 not in kept["b"]
    assert all(len(v) == TABLE_I[index] - 5 for v in kept.values())
    new = blocks(pruned)[index]
    assert torch.equal(new.conv1_v.weight, block.conv1_v.weight[kept["a"]])
    assert torch.equal(new.conv1_h.weight, block.conv1_h.weight[kept["b"]][:, kept["a"]])
    assert torch.equal(new.bn1.running_var, block.bn1.running_var[kept["b"]])
    assert torch.equal(new.conv2_h.weight, block.conv2_h.weight[:, kept["c"]])
    x = torch.rand(1, 3, 48, 64)
    assert pruned(x).shape == (1, 1, 48, 64) and pruned.features(x).shape[1] == 64  # the solver reads 64
    assert torch.equal(pruned.solver.weight, net.solver.weight)
    assert count_macs(pruned, 48, 64) < count_macs(net, 48, 64)


def test_a_pruned_student_loads_from_its_widths():
    pruned, _ = prune_block(prune_block(trained_like(), 2, 16)[0], 6, 40)
    rebuilt = build_network({"arch": "student", "widths": pruned.widths})
    rebuilt.load_state_dict(pruned.state_dict())  # strict: the same shapes, so every command loads it
    x = torch.rand(1, 3, 48, 64)
    assert torch.allclose(rebuilt.eval()(x), pruned.eval()(x))


def test_a_pruned_student_exports_with_parity(tmp_path):
    pruned, _ = prune_block(trained_like(), 4, 32)
    side = export_student(pruned, 48, 64, tmp_path / "pruned.onnx", 17, ExportInfo(), parity_tol=1e-4)
    assert (tmp_path / "pruned.onnx").is_file() and side  # parity against ONNX Runtime checked inside


@pytest.mark.parametrize(
    ("widths", "needle"),
    [([64] * 8, "widths needs 9 inner widths"), ([0, *TABLE_I[1:]], "each in \\[1, the block's channels")],
)
def test_bad_widths_are_one_line(widths, needle):
    with pytest.raises(CreamError, match=needle):
        Student(widths=widths)


def test_a_block_never_reaches_zero_channels():
    with pytest.raises(CreamError, match="block 0 has 64 inner channels: cannot remove 64"):
        prune_block(Student(), 0, 64)
    with pytest.raises(CreamError, match="block index must be in"):
        prune_block(Student(), 9, 1)


def test_model_widths_is_a_config_key(make_cfg):
    from cream.tasks.teacher_supply import arch_of

    widths = [48, 64, 64, 64, 96, 128, 128, 64, 32]
    net = build_network(arch_of(make_cfg([f"model.widths=[{','.join(map(str, widths))}]"]).model))
    assert net.widths == widths

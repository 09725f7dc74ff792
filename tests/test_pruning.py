"""Channel pruning of the students (issue 16, the mechanics; FastDepth: issue 26): a step removes the chosen
channels, the pruned network keeps its output shape, its distillation point and export parity, and loads by
widths."""

from __future__ import annotations

import pytest
import torch

from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import FastDepth, NetworkError, Student, Teacher, build_network
from cream.models.pruning import blocks, prune_block
from cream.models.stats import count_macs, count_parameters
from cream.netadapt.block_timing import block_shapes, candidate_widths, timed_widths, width_macs
from cream.netadapt.latency_table import GROUP

TABLE_I = [64] * 4 + [128] * 3 + [64] * 2  # the inner widths
FULL = [*TABLE_I, 64, 64]  # and the decoder's trunks at 1/4 and 1/2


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
    assert net.widths == FULL and [b.mid for b in blocks(net)] == TABLE_I
    assert abs(count_parameters(net) / 1e6 - 1.46) < 0.01  # Table I: 1.46 M


@pytest.mark.parametrize("index", [0, 5, 8])
def test_a_pruning_step_removes_the_chosen_channels_and_keeps_the_rest(index):
    net = trained_like()
    block = blocks(net)[index]
    with torch.no_grad():
        block.conv1_v.weight[3].zero_()  # the least important filter of tensor a
        block.bn1.weight[7] = 0.0  # and of tensor b
    pruned, kept = prune_block(net, index, 5)
    assert pruned.widths[index] == TABLE_I[index] - 5 and net.widths == FULL  # a copy, the original intact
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
    [([64] * 8, "widths needs 9 inner widths"), ([0, *TABLE_I[1:]], "each in \\[1, Table I's")],
)
def test_bad_widths_are_one_line(widths, needle):
    with pytest.raises(CreamError, match=needle):
        Student(widths=widths)


def test_a_block_never_reaches_zero_channels():
    with pytest.raises(CreamError, match="block 0 has 64 inner channels: cannot remove 64"):
        prune_block(Student(), 0, 64)
    with pytest.raises(CreamError, match="block index must be in"):
        prune_block(Student(), 11, 1)


def test_model_widths_is_a_config_key(make_cfg):
    from cream.settings.training import arch_of

    widths = [48, 64, 64, 64, 96, 128, 128, 64, 32]
    net = build_network(arch_of(make_cfg([f"model.widths=[{','.join(map(str, widths))}]"]).model))
    assert net.widths == [*widths, 64, 64]  # nine widths: Table I's trunks


@pytest.mark.parametrize("trunk", [9, 10])
def test_a_decoder_trunk_prunes_its_dead_channels_exactly_and_keeps_the_teachers_64(trunk, tmp_path):
    """widths[9] and [10]: the channels a deconvolution writes, its block adds onto and the next deconvolution
    reads. Channels that both BatchNorms writing them zero (gamma = beta = 0) carry nothing."""
    net = trained_like()
    up, block = net.decoder[2 * (trunk - 9)], net.decoder[2 * (trunk - 9) + 1]
    dead = torch.arange(1, 64, 3)
    with torch.no_grad():
        for bn in (up.bn, block.bn2):
            bn.weight[dead] = 0.0
            bn.bias[dead] = 0.0
    pruned, kept = prune_block(net, trunk, len(dead))
    assert set(kept["trunk"]).isdisjoint(dead.tolist()) and pruned.widths[trunk] == 64 - len(dead)
    x = torch.rand(1, 3, 48, 64)
    assert torch.allclose(pruned(x), net(x), atol=1e-5) and pruned.features(x).shape[1] == 64
    assert count_macs(pruned, 48, 64) < count_macs(net, 48, 64)
    rebuilt = build_network({"arch": "student", "widths": pruned.widths})
    rebuilt.load_state_dict(pruned.state_dict())
    export_student(pruned, 48, 64, tmp_path / "trunk.onnx", 17, ExportInfo(), parity_tol=1e-4)


# ----- FastDepth (issue 26): its 15 widths prune like Table I's inner widths ---------------------------
def fastdepth_like(seed: int = 0) -> FastDepth:
    torch.manual_seed(seed)
    net = FastDepth(adapter=True)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.weight.uniform_(0.1, 1.0)
                m.bias.uniform_(-0.1, 0.1)
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.5, 1.5)
    return net.eval()


@pytest.mark.parametrize("index", range(15))
def test_a_fastdepth_width_prunes_its_dead_channels_exactly(index):
    """Channels whose BatchNorms give 0 (gamma = beta = 0 in every producer, a skip's two included) carry
    nothing: removing them, as the |gamma| ranking does first, leaves the depth unchanged."""
    net = fastdepth_like()
    producers, readers = net.width_groups()[index]
    dead = torch.arange(0, net.widths[index], 4)  # every fourth channel
    with torch.no_grad():
        for p in producers:
            p.bn.weight[dead] = 0.0
            p.bn.bias[dead] = 0.0
    x = torch.rand(1, 3, 48, 64)
    pruned, kept = prune_block(net, index, len(dead))
    assert set(kept["out"]).isdisjoint(dead.tolist()) and pruned.widths[index] == net.widths[index] - len(
        dead
    )
    assert torch.allclose(pruned(x), net(x), atol=1e-5)
    assert net.widths == list(FastDepth.FULL_WIDTHS)  # the original is untouched
    rebuilt = build_network({"arch": "fastdepth", "adapter": True, "widths": pruned.widths})
    rebuilt.load_state_dict(pruned.state_dict())  # loads by widths, as a pruned checkpoint does
    assert torch.equal(rebuilt.eval()(x), pruned(x)) and pruned.features(x).shape == (1, 64, 48, 64)
    assert all(r[0].conv.groups == pruned.widths[index] for r in pruned.width_groups()[index][1])


def test_fastdepth_widths_are_checked_and_its_skips_tie_encoder_and_decoder():
    groups = FastDepth().width_groups()
    assert [len(p) for p, _ in groups] == [1, 2, 1, 2, 1, 2] + [1] * 9  # skips at widths 1, 3 and 5
    with pytest.raises(NetworkError, match="FastDepth widths needs 15 widths"):
        FastDepth(widths=[32] * 14)
    with pytest.raises(NetworkError, match="cannot be pruned"):
        prune_block(Teacher(layers=(1, 1, 1, 1), width=16), 0, 1)


def test_table_keys_macs_and_timed_widths_of_both_students():
    shapes = block_shapes(FastDepth(), 240, 320)  # padded to 256x320 inside: 1/2 is 160x128
    assert shapes[0] == "g0_c32_160x128" and shapes[1] == "g1_c64_160x128" and len(set(shapes)) == 15
    assert shapes[13] == "g13_c1024_10x8" and shapes[14] == "g14_c512_10x8"  # before its upsample
    assert all(GROUP.match(s) for s in shapes)
    for net, index in ((Student(), 5), (FastDepth(), 3), (FastDepth(), 14)):
        widths = candidate_widths(net.widths[index], 8)
        exact = {w: count_macs(prune_block(net, index, net.widths[index] - w)[0], 48, 64) for w in widths[1:]}
        base = count_macs(net, 48, 64)
        fitted = width_macs(net, index, widths, 48, 64)  # three counted, the rest by the quadratic
        assert fitted[widths[0]] == 0 and all(
            fitted[w] == pytest.approx(exact[w] - base, rel=1e-9, abs=1) for w in widths[1:]
        )
    assert timed_widths(64, 8, 7) == [56, 48, 40, 32, 24, 16, 8]  # Table I's 64: every width, as before
    assert timed_widths(1024, 8, 4) == [1016, 680, 344, 8]

"""prune.py: the NetAdapt-style search on latency tables, its outputs, the Jetson block bundle, bad input.

The searches here read hand-made tables (or time a tiny network), so every step is deterministic; the fps
figures of the README come from the benchmark runs, never from these tests.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
from pathlib import Path

import pytest
import torch
from omegaconf import open_dict

from cream.errors import CreamError
from cream.export.onnx_export import ExportInfo, export_student
from cream.models import FastDepth, NetworkError
from cream.models.peers import peer_name
from cream.models.student import Student
from cream.netadapt.block_timing import block_shapes, candidate_widths, write_block_files
from cream.netadapt.latency_table import LatencyTable, TableError, read_table, write_table
from cream.netadapt.search import proposals
from cream.runtime.checkpoint import load_trained, write_trained
from cream.tasks.evaluate import evaluate
from cream.tasks.prune import prune
from helpers.cli import run_cli
from helpers.config import compose_cfg
from helpers.tables import linear_table

H, W = 48, 64  # debug=fast's resolution, so the tables fit the session's tiny runs


def ckpt_of(run: Path) -> Path:
    return next((run / "checkpoints").glob("best-*.ckpt"))


def prune_cfg(runs, data_dir, tmp_path, *extra: str):
    overrides = [
        f"ckpt={ckpt_of(runs['r'])}",
        f"resolution=[{H},{W}]",
        "prune.proposal_steps=1",
        "prune.finetune_steps=2",
        "prune.final_steps=2",
        "prune.val_images=2",
        "prune.step_fraction=0.05",
        *extra,
    ]
    cfg = compose_cfg(overrides, tmp_path, data_dir, name="prune")
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "prune_run")
    return cfg


# ----- latency tables -----------------------------------------------------------------------------------
def test_a_table_round_trips_and_predicts_from_the_block_deltas(tmp_path):
    path = linear_table(tmp_path / "t.csv")
    table = read_table(str(path))
    assert table.resolution == (H, W) and table.network_ms == 2.0 and table.device == "recorded"
    net = Student()
    shapes, full = block_shapes(net, H, W), net.widths
    assert table.predict(shapes, full, full) == pytest.approx(2.0)
    widths = [*full[:8], 32, *full[9:]]  # the last block 64 -> 32: 0.32 ms less
    assert table.predict(shapes, full, widths) == pytest.approx(2.0 - 0.32)


def test_blocks_of_one_shape_share_entries_and_widths_step_by_the_granularity():
    shapes = block_shapes(Student(), 240, 320)
    assert shapes[:4] == ["c64_k3x3_80x60"] * 4 and shapes[7] == shapes[0]  # encoder and decoder 1/4 blocks
    assert shapes[4] == shapes[5] == "c128_k3x5_40x30" and shapes[6] == "c128_k3x7_40x30"
    assert shapes[8] == "c64_k3x3_160x120"
    assert shapes[9:] == ["g9_c64_80x60", "g10_c64_160x120"]  # the decoder's trunks, each its own entry
    pruned = Student(widths=[*Student.FULL_WIDTHS[:9], 32, 16])
    assert block_shapes(pruned, 240, 320) == shapes  # keys name Table I's shape, so one table serves a search
    assert candidate_widths(64, 8) == [64, 56, 48, 40, 32, 24, 16, 8]
    assert candidate_widths(60, 8)[:2] == [60, 56]  # a width off the grid steps onto it


def test_measured_savings_are_fitted_to_a_line_in_the_block_multiply_adds():
    from cream.netadapt.block_timing import block_macs, fit_deltas

    shape = "c64_k3x3_80x60"
    noisy = {64: 0.0, 56: 0.05, 48: -0.3, 40: -0.1, 32: -0.5, 8: -0.6}  # timing noise on a real trend
    macs = {w: block_macs(shape, w) - block_macs(shape, 64) for w in candidate_widths(64, 8)}
    fitted = fit_deltas(noisy, macs)
    assert fitted[64] == 0.0 and all(
        fitted[a] > fitted[b] for a, b in zip([56, 48, 40, 32], [48, 40, 32, 8], strict=True)
    )
    slope = fitted[8] / (block_macs(shape, 8) - block_macs(shape, 64))
    assert all(
        fitted[w] == pytest.approx(slope * (block_macs(shape, w) - block_macs(shape, 64))) for w in noisy
    )
    slower = fit_deltas({64: 0.0, 32: 0.2, 8: 0.1}, macs)  # narrower measured slower: no saving, never a cost
    assert set(slower.values()) == {0.0}


TABLE_HEAD = "# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\n"


@pytest.mark.parametrize(
    "text, needle",
    [
        ("kind,shape,mid,ms\n", "line 1 must be '# cream latency table 1'"),
        ("# cream latency table 1\nkind,shape,mid,ms\nnetwork,student,0,2\n", "no '# resolution"),
        ("# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\n", "no 'network' row"),
        ("# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nnetwork,student,0,-1\n", "line 4"),
        ("# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nblock,c64,8,1\n", "c<channels>"),
        ("# cream latency table 1\n# resolution: 48\nkind,shape,mid,ms\nnetwork,student,0,1\n", "<W>x<H>"),
        (
            "# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nnetwork,student,0,inf\n",
            "finite",
        ),
        (
            "# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nnetwork,student,0,1e308\n",
            "finite",
        ),
        (
            "# cream latency table 1\n# resolution: 64x48\nkind,shape,mid,ms\nnetwork,student,0,nan\n",
            "finite",
        ),
    ],
)
def test_a_bad_table_is_one_line_naming_the_file(tmp_path, text, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(TableError, match="bad.csv") as err:
        read_table(str(path))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_proposals_ask_the_step_and_never_prune_a_block_to_zero(tmp_path):
    table = read_table(str(linear_table(tmp_path / "t.csv")))
    net = Student()
    shapes = block_shapes(net, H, W)
    offers = proposals(net, shapes, table, 0.1, 8)
    assert {p["block"] for p in offers} == set(range(11))  # 9 blocks and the decoder's 2 trunks
    assert all(p["from"] - p["to"] == 16 and p["meets"] for p in offers)  # 16 channels save 0.16 >= 0.1
    tiny = Student(widths=[8] * 11)
    assert proposals(tiny, shapes, table, 0.1, 8) == []  # every block at the granularity: nothing to offer


# ----- the search ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_prune_meets_a_target_and_writes_a_loadable_student(runs, data_dir, tmp_path):
    table = linear_table(tmp_path / "t.csv")
    report = prune(prune_cfg(runs, data_dir, tmp_path, f"latency_table={table}", "target_ms=1.9"))
    out = tmp_path / "prune_run"
    assert report["status"] == "target met" and len(report["points"]) == 2
    choice = report["points"][1]["choice"]
    assert choice["from"] - choice["to"] == 16 and report["final"]["predicted_ms"] == pytest.approx(1.84)
    assert "test" in report["final"] and "test" in report["points"][0]
    for name in ("pruned.ckpt", "pareto.json", "pareto.md", "pareto.png"):
        assert (out / name).stat().st_size > 0
    assert json.loads((out / "pareto.json").read_text())["final"]["widths"] == report["final"]["widths"]
    run = load_trained(out / "pruned.ckpt")
    assert run.net.widths == report["final"]["widths"] and run.net.solver.in_channels == 64
    assert run.config["pruning"]["from"] == str(ckpt_of(runs["r"]))
    export_student(
        run.net, H, W, tmp_path / "p.onnx", 17, ExportInfo(checkpoint="pruned"), parity_tol=1e-4
    )  # exports like Table I
    cfg = compose_cfg([f"ckpt={out / 'pruned.ckpt'}"], tmp_path, data_dir, name="eval")
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "eval_run")
    evaluate(cfg, overrides=[f"ckpt={out / 'pruned.ckpt'}"])
    assert 0 <= json.loads((tmp_path / "eval_run" / "metrics.json").read_text())["delta1"] <= 1


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture) or prunes
def test_a_target_already_met_says_so_and_writes_the_unpruned_point(runs, data_dir, tmp_path):
    table = linear_table(tmp_path / "t.csv")
    with pytest.raises(CreamError, match="nothing to prune: the unpruned student already runs at 500.0 fps"):
        prune(prune_cfg(runs, data_dir, tmp_path, f"latency_table={table}", "target_fps=400"))
    report = json.loads((tmp_path / "prune_run" / "pareto.json").read_text())
    assert len(report["points"]) == 1 and report["points"][0]["widths"] == Student().widths


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture) or prunes
def test_an_unreachable_target_stops_at_the_minimum_widths_and_keeps_the_point(runs, data_dir, tmp_path):
    table = linear_table(tmp_path / "t.csv", per_channel=0.001)  # the 11 widths hold 0.896 of its 2 ms
    cfg = prune_cfg(
        runs,
        data_dir,
        tmp_path,
        f"latency_table={table}",
        "target_ms=0.1",
        "prune.granularity=32",
        "prune.proposal_steps=0",
        "prune.finetune_steps=0",
        "prune.final_steps=0",
    )
    with pytest.raises(
        CreamError, match="target 10000.0 fps not reached: stopped: every block is at its minimum"
    ):
        prune(cfg)
    run = load_trained(tmp_path / "prune_run" / "pruned.ckpt")
    assert run.net.widths == [32] * 11


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture) or prunes
def test_a_table_for_another_resolution_is_one_line(runs, data_dir, tmp_path):
    table = linear_table(tmp_path / "t.csv", res=(240, 320))
    with pytest.raises(
        CreamError, match=r"is for 320x240, not resolution=\[48,64\]: pass resolution=\[240,320\]"
    ):
        prune(prune_cfg(runs, data_dir, tmp_path, f"latency_table={table}", "target_fps=1000"))


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture) or prunes
@pytest.mark.parametrize(
    "extra, needle",
    [
        (
            ["backend=tensorrt", "target_fps=30"],
            "unknown backend 'tensorrt' (valid: cuda_fp16, openvino_bf16, openvino_fp32, openvino_int8, ",
        ),
        (["target_fps=30", "target_ms=10"], "give exactly one of target_fps"),
        (["target_fps=30", "resolution=[50,64]"], "multiples of 8"),
        (["target_fps=30", "prune.loss=kl"], "unknown prune.loss 'kl'"),
    ],
)
def test_bad_settings_are_one_line(runs, data_dir, tmp_path, extra, needle):
    with pytest.raises(CreamError) as err:
        prune(prune_cfg(runs, data_dir, tmp_path, *extra))
    assert needle in str(err.value)


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture) or prunes
def test_tensor_loss_needs_a_teacher_the_checkpoint_learnt_from(runs, data_dir, tmp_path):
    table = linear_table(tmp_path / "t.csv")
    with pytest.raises(
        CreamError, match=r"^prune.loss=tensor: the r checkpoint .* learnt from no teacher; prune"
    ):
        prune(
            prune_cfg(
                runs, data_dir, tmp_path, f"latency_table={table}", "target_ms=1.9", "prune.loss=tensor"
            )
        )


@pytest.mark.slow
def test_the_command_exits_2_with_one_line(runs, data_dir, tmp_path):
    proc = run_cli(
        ["prune.py", f"ckpt={ckpt_of(runs['r'])}", "backend=tensorrt", "target_fps=30"], tmp_path, data_dir
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()] and "unknown backend" in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("native_bf16", [False, True])
def test_a_local_search_times_the_blocks_and_the_network_on_the_backend(
    runs, data_dir, tmp_path, monkeypatch, native_bf16
):
    """... and fine-tunes in bf16 only where the CPU has it (the detection mocked both ways)."""
    monkeypatch.setattr("cream.device.bf16_supported", lambda: native_bf16)
    cfg = prune_cfg(
        runs,
        data_dir,
        tmp_path,
        "backend=torch_fp32",
        "target_fps=1000000",
        "prune.max_steps=1",
        "runs=3",
        "warmup=1",
        "prune.granularity=32",
    )
    with pytest.raises(CreamError, match="not reached: stopped after prune.max_steps=1"):
        prune(cfg)
    out = tmp_path / "prune_run"
    table = read_table(str(out / "latency_table.csv"))
    assert table.backend == "torch_fp32 (in-network, fitted)" and table.resolution == (H, W)
    report = json.loads((out / "pareto.json").read_text())
    assert [p["measured"] is not None for p in report["points"]] == [True, True]
    assert report["final"]["measured"]["mean"] > 0
    assert report["precision"] == ("bf16-mixed" if native_bf16 else "32-true")


@pytest.mark.slow
def test_fastdepth_prunes_like_table_i_and_its_pruned_checkpoint_runs_everywhere(runs, data_dir, tmp_path):
    """Issue 26: a FastDepth checkpoint (the session's R run's config, arch fastdepth) through a local search;
    pruned.ckpt is a FastDepth at the chosen widths that eval, export and bench.py's naming take."""
    r = load_trained(ckpt_of(runs["r"]))
    config = {**r.config, "arch": {"arch": "fastdepth", "adapter": False, "widths": None}}
    fd = write_trained(tmp_path / "fastdepth.ckpt", FastDepth(), "r", config)
    cfg = prune_cfg(
        runs, data_dir, tmp_path, f"ckpt={fd}", "backend=torch_fp32", "target_fps=1000000",
        "prune.max_steps=1", "runs=2", "warmup=1", "prune.granularity=64", "prune.table_points=2",
    )  # fmt: skip
    with pytest.raises(CreamError, match="not reached: stopped after prune.max_steps=1"):
        prune(cfg)
    out = tmp_path / "prune_run"
    table = read_table(str(out / "latency_table.csv"))
    assert len(table.blocks) == 15 and all(k.startswith("g") for k in table.blocks)
    assert all(len(v) == 2 + 1 for v in table.raw.values())  # two timed widths + the current one
    report = json.loads((out / "pareto.json").read_text())
    step = report["points"][1]["choice"]
    assert step["from"] > step["to"] and report["final"]["widths"][step["block"]] == step["to"]
    assert "model=fastdepth 'model.widths=[" in (out / "pareto.md").read_text()
    pruned = load_trained(out / "pruned.ckpt")
    assert isinstance(pruned.net, FastDepth) and pruned.net.widths == report["final"]["widths"]
    assert pruned.arch["widths"] == report["final"]["widths"] and peer_name(pruned.net) == "fastdepth_pruned"
    export_student(
        pruned.net, H, W, tmp_path / "p.onnx", 17, ExportInfo(checkpoint="pruned"), parity_tol=1e-4
    )
    cfg = compose_cfg([f"ckpt={out / 'pruned.ckpt'}"], tmp_path, data_dir, name="eval")
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "eval_run")
    evaluate(cfg, overrides=[f"ckpt={out / 'pruned.ckpt'}"])
    assert 0 <= json.loads((tmp_path / "eval_run" / "metrics.json").read_text())["delta1"] <= 1
    # the Jetson block bundle is Table I's: one line, exit 2, before any ONNX is written
    cmd = ["export.py", f"ckpt={fd}", "hardware=orin_nano", "latency_table=true", f"out_dir={tmp_path / 'x'}"]
    proc = run_cli(cmd, tmp_path, data_dir)
    assert proc.returncode == 2 and "not FastDepth's widths" in proc.stderr.strip().splitlines()[-1]
    assert not list((tmp_path / "x").rglob("*.onnx"))


# ----- the Jetson bundle --------------------------------------------------------------------------------
FAKE_TRTEXEC = """#!/usr/bin/env bash
# a recorded-format trtexec: GPU compute time = inner width / 1000 ms (from the file name)
onnx=""; for a in "$@"; do case $a in --onnx=*) onnx=${a#--onnx=};; esac; done
mid=$(basename "$onnx" .onnx); mid=${mid##*_m}; ms=$(awk "BEGIN{print $mid/1000}")
echo "[12/13/2026-10:48:01] [I] Latency: min = $ms ms, max = $ms ms, mean = $ms ms, median = $ms ms"
echo "[12/13/2026-10:48:01] [I] GPU Compute Time: min = $ms ms, max = $ms ms, mean = $ms ms, median = $ms ms"
"""


@pytest.mark.slow
def test_the_bundle_times_every_block_and_writes_the_table_prune_reads(runs, data_dir, tmp_path):
    from cream.export.jetson import write_block_bundle
    from cream.export.profiles import load_profile
    from cream.netadapt import latency_table

    out = tmp_path / "bundle"
    names = write_block_files(out, Student(), H, W, 16, 13)
    assert len(names) == 4 + 8 + 8 + 4 and all((out / n).is_file() for n in names)
    write_block_bundle(out, load_profile("tx2"), [f"{W}x{H}"], latency_table.__file__)
    fake = tmp_path / "trtexec"
    fake.write_text(FAKE_TRTEXEC)
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    missing = subprocess.run(
        ["bash", "run_blocks.sh"],
        cwd=out,
        env={**os.environ, "TRTEXEC": str(fake)},
        capture_output=True,
        text=True,
    )
    assert missing.returncode == 2 and "run bash run.sh first" in missing.stderr
    (out / "logs").mkdir(exist_ok=True)
    (out / "logs" / f"time_{W}x{H}_fp16.log").write_text(
        "[I] Latency: min = 2.5 ms, max = 2.5 ms, mean = 2.5 ms\n"
        "[I] GPU Compute Time: min = 2 ms, max = 2 ms, mean = 2 ms\n"
    )
    done = subprocess.run(
        ["bash", "run_blocks.sh"],
        cwd=out,
        env={**os.environ, "TRTEXEC": str(fake)},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    table = read_table(str(out / f"latency_table_{W}x{H}.csv"))
    assert table.network_ms == 2.0 and table.ms("c64_k3x3_16x12", 48) == pytest.approx(0.048)
    assert "fp16" in table.device
    report = prune(
        prune_cfg(
            runs,
            data_dir,
            tmp_path,
            f"latency_table={out / f'latency_table_{W}x{H}.csv'}",
            "target_ms=1.99",
            "prune.granularity=16",
        )
    )
    assert report["status"] == "target met" and report["final"]["measured"] is None
    assert report["final"]["widths"][9:] == [64, 64]  # the device table times blocks: the trunks stay
    assert (
        torch.load(tmp_path / "prune_run" / "pruned.ckpt", weights_only=True)["hyper_parameters"]["regime"]
        == "r"
    )


@pytest.mark.parametrize(
    ("key", "value"), [("target_fps", "fast"), ("target_ms", "soon"), ("target_fps", -3)]
)
def test_a_target_that_is_no_positive_number_is_one_line(key, value):
    from omegaconf import OmegaConf

    from cream.settings.prune_keys import target_ms

    cfg = OmegaConf.create({"target_fps": None, "target_ms": None, key: value})
    with pytest.raises(CreamError, match=rf"{key} must be a positive number, got .*\(e.g. {key}=30\)"):
        target_ms(cfg)


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture)
def test_a_table_without_the_network_s_blocks_is_one_line(runs, data_dir, tmp_path):
    table = LatencyTable((H, W), 2.0, {})  # the network's time, but no block rows
    table.device, table.backend = "recorded", "test"
    write_table(str(tmp_path / "empty.csv"), table)
    with pytest.raises(CreamError, match=r"empty.csv has no entry for block .* time that shape") as err:
        prune(prune_cfg(runs, data_dir, tmp_path, f"latency_table={tmp_path / 'empty.csv'}", "target_ms=1.9"))
    assert type(err.value) is CreamError and "\n" not in str(err.value)


def test_the_jetson_block_bundle_is_table_i_s():
    from cream.netadapt.block_timing import check_block_files

    check_block_files(Student(widths=[64] * 4 + [8] * 3 + [64, 8]))
    with pytest.raises(
        NetworkError, match="block bundle times the Table I student's blocks, not FastDepth's"
    ):
        check_block_files(FastDepth())


@pytest.mark.slow  # trains the session's two tiny runs (runs fixture)
def test_a_fine_tune_that_diverges_is_one_line_naming_prune_lr(runs, data_dir, tmp_path):
    """The fine-tunes are train.py's DepthModule in a Lightning loop: its non-finite-loss check, reworded."""
    table = linear_table(tmp_path / "t.csv")
    cfg = prune_cfg(runs, data_dir, tmp_path, f"latency_table={table}", "target_ms=1.9", "prune.lr=1e30")
    with pytest.raises(
        CreamError, match=r"non-finite depth loss .* in a fine-tune: lower prune.lr \(now 1e\+30\)"
    ):
        prune(cfg)


@pytest.mark.slow  # a subprocess export
def test_export_latency_table_true_adds_the_block_bundle_beside_the_jetson_bundle(tmp_path, data_dir):
    out = tmp_path / "bundle"
    cmd = ["export.py", "ckpt=null", "hardware=orin_nano", "latency_table=true", f"out_dir={out}"]
    proc = run_cli([*cmd, "resolutions=[[48,64]]", "calib_images=0"], tmp_path, data_dir)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / "export.json").read_text())
    assert summary["block_bundle"] == str(out / "run_blocks.sh") and summary["blocks"]
    assert all((out / name).is_file() for name in summary["blocks"])
    assert (out / "latency_table.py").read_text().startswith("#!/usr/bin/env python3")
    assert "bash run_blocks.sh" in proc.stdout

"""The README's generated figures: each block quotes the latest result file of its measurements, with the
machine and date, from the ledger (cream.reporting.ledger). Standard library only."""

from __future__ import annotations

import statistics
from collections.abc import Callable
from typing import Any

from cream.registry import Registry
from cream.reporting.ledger_files import figure, latest, machine_line, markdown_table, when_line

Entries = list[dict[str, Any]]
STREAM = "openvino_int8_avx2_stream"


def _fps(entry: dict[str, Any], resolution: str, backend: str) -> list[float]:
    """The mean fps of each run of a bench-shaped result file (its `runs`, each with bench.json's rows)."""
    return [
        row["fps"]["mean"]
        for run in entry["runs"]
        for row in run["rows"]
        if row["resolution"] == resolution and row["backend"] == backend
    ]


def _g(x: float) -> str:
    return f"{x:.2f}".rstrip("0").rstrip(".") if round(x, 1) != x else f"{x:.1f}"


def _spread(values: list[float]) -> str:
    return f"{_g(min(values))}-{_g(max(values))}"


def int8_epyc(entries: Entries) -> dict[str, Any]:
    """Table I's int8 speed on the AVX2-only EPYC: the latest bench run of its best backend."""
    e = latest(entries, "table5-epyc-avx2")
    small, large = _fps(e, "320x240", STREAM), _fps(e, "640x480", STREAM)
    return {
        "entry": e,
        "small": small,
        "large": large,
        "median_small": statistics.median(small),
        "median_large": statistics.median(large),
        "fp32_small": _fps(e, "320x240", "torch_fp32"),
        "fp32_large": _fps(e, "640x480", "torch_fp32"),
        "shares": [
            r["roofline_fraction"] for run in e["runs"] for r in run["rows"] if "roofline_fraction" in r
        ],
    }


def readme_tour(entries: Entries) -> str:
    job_e, job_x = latest(entries, "main-job-epyc"), latest(entries, "main-job-xeon")
    t5x, ev = latest(entries, "table5-xeon"), latest(entries, "eval-speed-xeon-loaded")
    slam, abl = latest(entries, "slam-orbslam3"), latest(entries, "ablation-xeon")
    i8 = int8_epyc(entries)
    e = i8["entry"]
    rows = [
        [
            "1. `train.py`",
            f"not timed on this recipe (the old one, 160x120, batch 12, 6 epochs in bf16: "
            f"{figure(job_x, 'wall')}, {when_line(job_x)})",
            f"{figure(job_e, 'wall')} with the world cached, idle ({when_line(job_e)}); test delta1 "
            f"{figure(job_e, 'test_delta1')} against the constant baseline's "
            f"{figure(job_e, 'baseline_delta1')}",
        ],
        [
            "2. `eval.py`",
            f"{figure(ev, 'bf16')} images/s in bf16, {figure(ev, 'fp32')} in fp32 (a 5-epoch R student, the "
            "120 "
            "test images at 120x160, on the loaded machine; date not recorded)",
            "not measured",
        ],
        [
            "3. `bench.py`",
            f"320x240: OpenVINO int8 stream {figure(t5x, 'stream_320')} fps, synchronous int8 "
            f"{figure(t5x, 'int8_320')} ({when_line(t5x)}; earlier runs in the ledger)",
            f"four backends (`'backends=[torch_fp32,openvino_int8_stream,openvino_int8_avx2,{STREAM}]'`), "
            "idle, "
            f"{len(i8['small'])} runs of about 2 min: 320x240: OpenVINO int8 avx2 stream median "
            f"{_g(i8['median_small'])} fps ({_spread(i8['small'])}), PyTorch fp32 "
            f"{_spread(i8['fp32_small'])}; "
            f"640x480: median {_g(i8['median_large'])} ({_spread(i8['large'])}) and "
            f"{_spread(i8['fp32_large'])} "
            f"({when_line(e)}; the earlier day in the ledger)",
        ],
        [
            "4. `slam.py`",
            f"not timed as written; with ORB-SLAM3 at 320x240 over 300 frames: {figure(slam, 'orbslam3_s')} "
            "s "
            f"(the odometry: {figure(slam, 'odometry_s')} s), on a shared machine (which and when not "
            "recorded)",
            "not measured",
        ],
        [
            "5. the ablation",
            f"{figure(abl, 'wall')} min wall for its 15 jobs ({figure(abl, 'cpu')} min CPU), {abl['date']}",
            "not measured",
        ],
        ["6. `report.py`", "not timed", "not timed"],
    ]
    return markdown_table(
        [
            "step",
            "Intel Xeon: AVX-512, AVX512-BF16, AMX (bf16 native)",
            "AMD EPYC (Zen 3): AVX2 and FMA only (fp32)",
        ],
        rows,
    )


def readme_few_labels(entries: Entries) -> str:
    e = latest(entries, "few-labels-idle-epyc")
    return (
        "On this world the ablation's transfer students sit inside R's seed spread\n"
        "([The ablation, over seeds](docs/training.md#the-ablation-over-seeds)). Where transfer pays, a "
        "teacher on "
        "frames without labels, "
        "`python train.py -m experiment=few_labels seed=0,1,2,3,4` has T and T+TR beat R on every one of "
        "the 5 "
        f"seeds (test abs_rel {figure(e, 't_abs_rel')} against {figure(e, 'r_abs_rel')}); with the video "
        f"rows it took {figure(e, 'wall')} min wall for the whole command (nine regimes, the teacher and "
        f"the world) on the EPYC ({e['date']}) and was not measured on the "
        "Xeon ([Few labels](docs/training.md#few-labels-transfer-where-it-pays)).\n"
    )


PEERS = (  # network, params, regime, row of the decision table's accuracy, ratio figure of the rerun
    ("Table I student", "1.46 M", "R", 0, None),
    ("Table I student", "1.46 M", "T", 1, None),
    ("Table I pruned by prune.py to FastDepth's fps (retrained)", "0.21 M", "R", 2, "pruned_ratio"),
    ("Table I pruned by prune.py to FastDepth's fps (retrained)", "0.21 M", "T+TR", 3, "pruned_ratio"),
    ("FastDepth", "3.96 M", "R", 5, "fastdepth_ratio"),
    ("FastDepth", "3.96 M", "T", 6, "fastdepth_ratio"),
    ("Depth Anything V2 Small (random weights, for scale)", "24.8 M", "-", None, "dav2_ratio"),
)


def readme_peers(entries: Entries) -> str:
    runs = [e for e in entries if e["measurement"] == "decision-table-epyc"]  # oldest first, as load gives
    acc = next(e for e in runs if "tables" in e)  # the run that scored the sweeps' students
    speed = runs[-1]
    table = acc["tables"]["t1"]["rows"]
    rows = []
    for name, params, regime, i, ratio in PEERS:
        abs_rel, d1 = (table[i][5], table[i][6] + "%") if i is not None else ("-", "-")
        rows.append([name, params, regime, abs_rel, d1, f"{figure(speed, ratio):.2f}" if ratio else "1.00"])
    lead = (
        f"On the {machine_line(speed)} (2 cores): accuracy from `experiment=few_labels` (the same recipe, "
        "64x48, 5 "
        f"seeds, mean ± std; {when_line(acc)}), speed as the ratio to Table I's fps at 320x240 on each "
        "network's "
        f"best backend in one bench.py run ({when_line(speed)}; the VM's speed drifts between runs, so the "
        "ratio "
        "is the figure to carry; the fps themselves: [Measured](docs/measured.md)); not measured on the "
        "Xeon:\n\n"
    )
    return lead + markdown_table(
        ["network", "params", "regime", "test abs_rel", "test δ1", "× Table I fps"], rows
    )


def readme_int8(entries: Entries) -> str:
    i8 = int8_epyc(entries)
    e = i8["entry"]
    speed = latest(entries, "decision-table-epyc")
    met_small = sum(v >= 30 for v in i8["small"])
    met_large = sum(v >= 8 for v in i8["large"])
    shares = i8["shares"]
    return (
        "On a CPU without VNNI or AMX (the AVX2-only EPYC) the Table I student's int8 inference "
        f"(`{STREAM}`) "
        f"reaches a median {_g(i8['median_small'])} fps at 320x240 and {_g(i8['median_large'])} at 640x480 "
        "over "
        f"{len(i8['small'])} idle runs ({when_line(e)}; the 30 fps goal met in {met_small}, the 8 fps goal "
        "in "
        f"{met_large}), at {round(100 * min(shares))}-{round(100 * max(shares))}% of the int8 roofline "
        "measured in "
        "the same run: the misses are the VM's slower spells; the earlier day's runs are in the ledger "
        "([Measured](docs/measured.md)). FastDepth (`model=fastdepth`) runs "
        f"{figure(speed, 'fastdepth_ratio'):.2f}x "
        f"and Table I pruned to FastDepth's speed {figure(speed, 'pruned_ratio'):.2f}x faster than Table I "
        "there "
        f"({when_line(speed)}).\n"
    )


def readme_suite(entries: Entries) -> str:
    e = latest(entries, "suite-ci")
    return (
        f"CPU only, offline, on two pytest-xdist workers (`-n 0`: serially): {figure(e, 'tests')} on the "
        f"{machine_line(e)} (2 cores, {e['date']}; {figure(e, 'with_install')} min with the install); "
        "`.ci/run` runs exactly "
        "the set-up command and this test command (plus `ruff check .`). The timings on both machines, what "
        "the "
        "tests cover and the quick subset while developing: [Testing](docs/testing.md).\n"
    )


BLOCKS: Registry[Callable[[Entries], str]] = Registry(
    "ledger block",
    {
        "readme-tour": readme_tour,
        "readme-few-labels": readme_few_labels,
        "readme-peers": readme_peers,
        "readme-int8": readme_int8,
        "readme-suite": readme_suite,
    },
)


def decision_rerun(entries: Entries) -> str:
    """docs/measured.md: the decision table's fps from its latest bench run, with the ratio to Table I."""
    e = latest(entries, "decision-table-epyc")
    rows = []
    for label, key in (
        ("Table I student", "table1"),
        ("prune.py's shape at FastDepth's fps", "pruned"),
        ("FastDepth", "fastdepth"),
        ("FastDepth pruned by prune.py", "pruned_fastdepth"),
        ("Depth Anything V2 Small (random weights)", "dav2"),
    ):
        large = e["figures"].get(f"{key}_fps_640")
        fps = figure(e, f"{key}_fps")
        ratio = "1.00" if key == "table1" else f"{figure(e, key + '_ratio'):.2f}"
        rows.append(
            [
                label,
                e["backends"][key],
                f"{fps} ({large['value']})" if large else f"{fps} (not recorded)",
                ratio,
            ]
        )
    return (
        f"The latest run ({when_line(e)}, {machine_line(e)}): each network's best backend at 320x240, its "
        "fps "
        "there (640x480 in brackets) and the ratio to Table I's:\n\n"
        + markdown_table(["network", "best backend", "fps 320x240 (640x480)", "× Table I"], rows)
    )


BLOCKS.register("decision-rerun", decision_rerun)


def readme_peers_prose(entries: Entries) -> str:
    runs = [e for e in entries if e["measurement"] == "decision-table-epyc"]
    first, last = runs[0], runs[-1]
    faster = figure(last, "pruned_fps") / figure(last, "fastdepth_fps")
    return (
        "Table I with transfer is the most accurate; pruned by prune.py to FastDepth's speed on the backend "
        "it was "
        f"pruned for ({figure(first, 'pruned_avx2_fps')} fps against {figure(first, 'fastdepth_avx2_fps')} "
        "there, "
        f"{when_line(first)}, before the avx2 graph's phase-aligned rewrite), Table I is still more "
        "accurate than "
        f"FastDepth with a twentieth of its parameters, and {faster:.1f}x faster on its own best backend in "
        "the "
        f"latest run ({when_line(last)}); transfer pays for Table I and FastDepth but not for that "
        "8-channel-trunk "
        "shape.\nThe figures, commands and why: [Measured](docs/measured.md).\n"
    )


BLOCKS.register("readme-peers-prose", readme_peers_prose)

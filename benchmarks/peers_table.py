"""The table a user decides from: accuracy over seeds against fps on the best backend, per student.

python benchmarks/peers_table.py --sweep student=logs/train/multiruns/<A> \
    --sweep fastdepth=logs/train/multiruns/<B> --bench logs/bench/runs/<time>_x86_cpu/bench.json \
    [--pruned logs/prune/runs/<time>/pareto.json]

Each sweep is a train.py multirun of one student (e.g. `experiment=few_labels seed=0,1,2,3,4`): per regime,
test abs_rel and delta1 as mean ± sample std over its seeds; R and the transfer regime with the lowest mean
abs_rel are shown. fps come from one bench.py run with `models=[...]` (the same machine, the same run): each
network's best backend at the chosen resolution, and its ratio to Table I's there. A prune.py run adds its
final network (its own fine-tune: one checkpoint) at the bench fps of `student_pruned`. Markdown on stdout.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

BASELINE = "r"


def sweep_rows(folder: Path) -> dict[str, list[dict]]:
    """regime -> the test metrics of each of its runs (one per seed)."""
    by: dict[str, list[dict]] = {}
    for path in sorted(folder.glob("*/metrics.json")):
        m = json.loads(path.read_text())
        by.setdefault(m["regime"], []).append({"seed": m["seed"], **m["test"]})
    return by


def mean_std(values: list[float], scale: float = 1.0, digits: int = 3) -> str:
    mean = statistics.fmean(values) * scale
    std = statistics.stdev(values) * scale if len(values) > 1 else 0.0
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def best_backend(bench: dict, name: str, resolution: str) -> tuple[str, float] | None:
    rows = [r for r in bench["rows"] if r["network"] == name and r["resolution"] == resolution and "fps" in r]
    if not rows:
        return None
    best = max(rows, key=lambda r: r["fps"]["mean"])
    return best["backend"], best["fps"]["mean"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="append", default=[], help="name=multirun folder (repeatable)")
    parser.add_argument("--bench", type=Path, required=True, help="bench.json of a models=[...] run")
    parser.add_argument("--resolution", default="320x240")
    parser.add_argument("--pruned", type=Path, default=None, help="a prune.py run's pareto.json")
    args = parser.parse_args()
    bench = json.loads(args.bench.read_text())
    nets = {n["name"]: n for n in bench["networks"]}
    ref = best_backend(bench, "student", args.resolution)
    lines = [
        f"| network | params (M) | GMACs {args.resolution} | regime | seeds | test abs_rel | test δ1 (%) "
        f"| best backend at {args.resolution} | fps | × Table I |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def speed(name: str) -> str:
        got = best_backend(bench, name, args.resolution)
        if got is None:
            return "- | - | -"
        ratio = f"{got[1] / ref[1]:.2f}" if ref else "-"
        return f"{got[0]} | {got[1]:.1f} | {ratio}"

    for item in args.sweep:
        name, folder = item.split("=", 1)
        runs = sweep_rows(Path(folder))
        transfer = [r for r in runs if r != BASELINE]
        best = min(transfer, key=lambda r: statistics.fmean(x["abs_rel"] for x in runs[r]), default=None)
        n = nets.get(name, {})
        params = f"{n['params'] / 1e6:.2f}" if n else "-"
        macs = (
            f"{n['gmacs'][args.resolution] / 1e9:.2f}" if n and args.resolution in n.get("gmacs", {}) else "-"
        )
        for regime in [BASELINE, best] if best else [BASELINE]:
            rows = runs[regime]
            rel = mean_std([r["abs_rel"] for r in rows])
            d1 = mean_std([r["delta1"] for r in rows], 100.0, 1)
            lines.append(
                f"| {name} | {params} | {macs} | {regime} | {len(rows)} | {rel} | {d1} | {speed(name)} |"
            )
    if args.pruned:
        p = json.loads(args.pruned.read_text())
        final = p["final"]
        test = final.get("test", {})
        lines.append(
            f"| prune.py's own network, widths {final['widths']} | - | - | prune.py fine-tune | 1 "
            f"| {test.get('abs_rel', float('nan')):.3f} | {100 * test.get('delta1', float('nan')):.1f} "
            f"| {speed('student_pruned')} |"
        )
    for name in nets:
        if not any(item.split("=", 1)[0] == name for item in args.sweep):
            lines.append(f"| {nets[name]['label']} | {nets[name]['params'] / 1e6:.2f} | "
                         f"{nets[name]['gmacs'].get(args.resolution, 0) / 1e9:.2f} | - | - | - | - "
                         f"| {speed(name)} |")  # fmt: skip
    m = bench["machine"]
    print(f"{m['cpu']} ({m['cores']} cores, {' '.join(m['isa'])}); bench: {args.bench}\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

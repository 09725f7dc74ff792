"""Wall and CPU time of an ablation multirun, per job, per regime (mean over seeds) and in total.

    python benchmarks/ablation_times.py logs/train/multiruns/<time> [--out times.json]

Reads each job's metrics.json (`duration_s`: wall time of the job from config to results; `cpu_s`: the
process CPU time over all its threads). On a 2-core machine CPU / wall near 2 means the job had both cores.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from cream.reporting.ledger import add_ledger_flag, to_ledger

ORDER = ("teacher", "r", "t", "tr", "t_tr")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweep", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    add_ledger_flag(ap)
    args = ap.parse_args()
    jobs = []
    for path in sorted(args.sweep.glob("*/metrics.json")):
        m = json.loads(path.read_text())
        jobs.append(
            {
                "job": path.parent.name,
                "regime": m["regime"],
                "seed": m.get("seed"),
                "wall_s": m.get("duration_s"),
                "cpu_s": m.get("cpu_s"),
                "epochs": m.get("epochs"),
            }
        )
    per: dict[str, list[dict]] = defaultdict(list)
    for j in jobs:
        per[j["regime"]].append(j)
    print("| regime | seeds | epochs | wall per run (min) | CPU per run (min) |")
    print("|---|---|---|---|---|")
    summary = {}
    for regime in sorted(per, key=lambda r: ORDER.index(r) if r in ORDER else 99):
        rows = per[regime]
        wall = sum(r["wall_s"] for r in rows) / len(rows) / 60
        cpu = sum(r["cpu_s"] or 0 for r in rows) / len(rows) / 60
        summary[regime] = {"runs": len(rows), "wall_min": round(wall, 2), "cpu_min": round(cpu, 2)}
        print(f"| {regime} | {len(rows)} | {rows[0]['epochs']} | {wall:.1f} | {cpu:.1f} |")
    total_wall = sum(j["wall_s"] for j in jobs) / 60
    total_cpu = sum(j["cpu_s"] or 0 for j in jobs) / 60
    print(f"\n{len(jobs)} jobs: {total_wall:.1f} min wall, {total_cpu:.1f} min CPU (sum over the jobs)")
    result = {"jobs": jobs, "regimes": summary, "total_wall_min": total_wall, "total_cpu_min": total_cpu}
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    to_ledger(args.ledger, result)


if __name__ == "__main__":
    main()

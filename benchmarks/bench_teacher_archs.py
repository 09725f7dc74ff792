"""Teacher throughput per transformers depth architecture, at the student's resolution.

    python benchmarks/bench_teacher_archs.py [--sizes 120x160] [--batch 1] [--repeats 3] [--only dpt,glpn]
        [--out logs/bench_teacher_archs.json]

Each architecture transformers registers for depth estimation is built from its configuration class's
defaults (the published sizes the class documents; random weights: tiny test configurations say nothing about
speed), saved with save_pretrained and read back as cream reads a teacher (`hf_teacher`), then
`teacher.features` is timed on a batch at each student size: the source runs at the input cream derives
for it (shown), the head's 64-channel tensor comes back at the student's size. fp32 always; bf16 where the
CPU runs it natively. Per row: the median images/s of `--repeats` timed passes and their min-max, after one
warm-up.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from cream import device
from cream.io import atomic_write_json
from cream.models.pretrained import hf_teacher
from cream.reporting.ledger import add_ledger_flag, to_ledger


def build(kind: str, folder: Path) -> tuple[Path, float, str]:
    """The architecture at its configuration's default sizes, random weights, saved; (folder, M params, the
    checkpoint the configuration class documents)."""
    import transformers

    config = transformers.AutoConfig.for_model(kind)
    torch.manual_seed(0)
    model = transformers.AutoModelForDepthEstimation.from_config(config)
    model.save_pretrained(folder / kind)
    doc = type(config).__doc__ or ""
    ref = doc.split("[", 1)[1].split("]", 1)[0] if "[" in doc else "?"
    return folder / kind, round(sum(p.numel() for p in model.parameters()) / 1e6, 1), ref


def time_teacher(folder: Path, precision: str, h: int, w: int, args) -> dict:
    teacher = hf_teacher(str(folder), precision=precision).eval()
    x = torch.rand(args.batch, 3, h, w)
    with torch.no_grad():
        teacher.features(x)  # warm-up
        rates = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            teacher.features(x)
            rates.append(args.batch / (time.perf_counter() - start))
    sh, sw = teacher.source_size(h, w)
    return {
        "student_input": f"{w}x{h}",
        "source_input": f"{sw}x{sh}",
        "precision": precision,
        "images_per_s": round(statistics.median(rates), 3),
        "min_max": [round(min(rates), 3), round(max(rates), 3)],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="120x160", help="student HxW sizes, comma-separated")
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--only", default="", help="model_types to time, comma-separated (default: all)")
    p.add_argument("--out", default="logs/bench_teacher_archs.json")
    add_ledger_flag(p)
    args = p.parse_args()
    from transformers.models.auto.modeling_auto import MODEL_FOR_DEPTH_ESTIMATION_MAPPING_NAMES as REGISTRY

    kinds = [k for k in sorted(REGISTRY) if not args.only or k in args.only.split(",")]
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    precisions = ["fp32", "bf16"] if device.bf16_supported() else ["fp32"]
    result = {
        "command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
        "machine": device.describe(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "batch": args.batch,
        "rows": [],
    }
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds:
            folder, params, ref = build(kind, Path(tmp))
            for h, w in sizes:
                for precision in precisions:
                    row = {"model_type": kind, "params_m": params, "reference": ref}
                    row.update(time_teacher(folder, precision, h, w, args))
                    result["rows"].append(row)
                    print(json.dumps(row), flush=True)
                    atomic_write_json(Path(args.out), result)  # after every row: a long run keeps its rows
            for f in folder.iterdir():  # free the disk before the next (the largest are 1.3 GB)
                f.unlink()
    print(f"wrote {args.out}")
    to_ledger(args.ledger, result)


if __name__ == "__main__":
    main()

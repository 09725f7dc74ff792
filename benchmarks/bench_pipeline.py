"""Camera to depth, end to end: predict.py's pipeline against its synchronous path, beside the network alone.

    python benchmarks/bench_pipeline.py [--ckpt null|latest|PATH] [--backends B1,B2] [--size 240x320]
        [--source 480x640] [--frames 300] [--fps 30] [--output video|bag|none] [--runs 50] [--warmup 10]
        [--calib 64 | --random-calib] [--out logs/bench_pipeline.json] [--ledger MEASUREMENT]

A synthetic video of `--frames` frames at `--source` (H x W, moving shapes on a gradient, mp4v at `--fps`) is
written to a temporary folder, then for each backend (default openvino_int8_avx2_stream, the int8 stream
backend with several frames in flight, and openvino_int8_avx2, its one-request sibling) the network runs at
`--size` (the Table I student; ckpt=null: untrained, for timing) and four figures are taken on one warm
DepthPredictor:
- network: the backend alone on one (1,3,H,W) array, as bench.py times it (its own timer for a _stream
  backend: `--runs` frames after `--warmup`);
- sync: predict.py's pipeline=false over the video, every stage one after another;
- pipelined: predict.py's pipeline over the video (decode, the network, colourise + encode + write
  overlapped);
- live: the pipeline with the video played at its own `--fps` (realtime=true): the frames it drops and the
  latency a camera of that rate would see.
`--output` is what the writer does: video (predict.py's depth.mp4, RGB | jet at the source size), bag (an MCAP
of 32FC1 depth at the network's size) or none (the depth is dropped: decode and the network only). Each row
gives end-to-end fps, latency p50 / p99 / max (ms, from a frame's arrival to its depth written), frames,
dropped, the network's fps inside the run, and the end-to-end fps as a fraction of the best network-alone fps
of all backends; p99 is also given in frame intervals of the `--fps` camera. --random-calib calibrates int8 on
random images (timing only; otherwise `--calib` training images of the checkpoint's dataset, or bench.py's
dataset for ckpt=null). Prints a table and writes the JSON `--out`.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from contextlib import contextmanager, nullcontext
from pathlib import Path

import cv2
import numpy as np
import torch
from bench_int8_cpu import default_dataset  # noqa: I001 (the sibling benchmark's bench.py dataset)

from cream.errors import CreamError
from cream.reporting.ledger import add_ledger_flag, to_ledger
from cream.runtime.bag_writer import DepthBagWriter
from cream.runtime.checkpoint import resolve_student
from cream.runtime.frame_io import DepthVideo, capture_frames, open_capture
from cream.runtime.predictor import DepthPredictor
from cream.runtime.stream import run_frames
from cream.runtime.timing import fps_stats, machine, time_backend

DEFAULT_BACKENDS = "openvino_int8_avx2_stream,openvino_int8_avx2"
MODES = (
    ("sync", False, False),
    ("pipelined", True, False),
    ("live", True, True),
)  # (name, pipeline, realtime)


def size_of(text: str) -> tuple[int, int]:
    h, w = (int(v) for v in text.lower().split("x"))
    return h, w


def synthetic_video(path: Path, frames: int, size: tuple[int, int], fps: float) -> None:
    """Moving discs on a moving gradient: a video that decodes like a camera's, not like noise."""
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for i in range(frames):
        base = np.stack([(xx + 3 * i) % 256, (yy + 2 * i) % 256, (xx + yy) / 4 % 256], -1).astype(np.uint8)
        for k in range(3):
            centre = (
                int(w * (0.2 + 0.3 * k) + 40 * np.sin(i / 15 + k)),
                int(h / 2 + 60 * np.cos(i / 20 + k)),
            )
            cv2.circle(base, centre, 30 + 10 * k, (40 * k, 255 - 60 * k, 120), -1)
        writer.write(base)
    writer.release()


def sink_for(kind: str, folder: Path, fps: float, jet_max: float):
    """predict.py's writer for `--output`: a sink factory for cream.runtime.stream.run_frames."""
    if kind == "video":
        return lambda: DepthVideo(folder / "depth.mp4", fps=fps, jet_max=jet_max)
    if kind == "bag":

        @contextmanager
        def bag():
            with DepthBagWriter(folder / "depth.mcap", depth_topic="/depth", info_topic="/info") as writer:
                yield lambda f: writer.write(f.depth, stamp_ns=f.seq * 10**9 // 30, frame_id="camera", K=None)

        return bag
    return lambda: nullcontext(lambda frame: None)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ckpt", default="null", help="null (an untrained Table I student), latest or a PATH")
    p.add_argument("--backends", default=DEFAULT_BACKENDS)
    p.add_argument("--size", default="240x320", help="the network's H x W")
    p.add_argument("--source", default="480x640", help="the video's H x W")
    p.add_argument("--frames", type=int, default=300)
    p.add_argument(
        "--fps", type=float, default=30.0, help="the video's frame rate (the live mode's arrivals)"
    )
    p.add_argument("--output", choices=("video", "bag", "none"), default="video")
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--calib", type=int, default=64)
    p.add_argument("--random-calib", action="store_true", help="int8 scales from random images: timing only")
    p.add_argument("--threads", type=int, default=0, help="the backends' CPU threads (0: all cores)")
    p.add_argument(
        "--cv-threads",
        type=int,
        default=None,
        help="OpenCV's own threads (decode, resize, colourise); default: its own",
    )
    p.add_argument("--out", default="logs/bench_pipeline.json")
    add_ledger_flag(p)
    args = p.parse_args()
    if args.cv_threads is not None:
        cv2.setNumThreads(args.cv_threads)
    (h, w), source = size_of(args.size), size_of(args.source)
    net, info, dataset = resolve_student(None if args.ckpt == "null" else args.ckpt, "logs")
    dataset = dataset or default_dataset()
    torch.manual_seed(0)
    rows, report = [], {"machine": machine(), "args": vars(args), "network_size": f"{w}x{h}"}
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "source.mp4"
        synthetic_video(video, args.frames, source, args.fps)
        caps = float(dataset.get("min_depth", 1e-3)), float(dataset.get("max_depth", 10.0))
        base = DepthPredictor(
            net=net, min_depth=caps[0], max_depth=caps[1], label=info.checkpoint or "untrained", height=h,
            width=w, work_dir=Path(tmp), dataset=dict(dataset), calib_images=args.calib, threads=args.threads,
            info=info,
        )  # fmt: skip
        if args.random_calib:
            base.calib_cache[(h, w)] = np.random.default_rng(0).random((8, 3, h, w), dtype=np.float32)
        for name in args.backends.split(","):
            predictor = base.on(name)
            try:
                backend = predictor.backend_for(h, w)
            except CreamError as err:
                rows.append({"backend": name, "note": f"not built: {err}"})
                continue
            if backend.run is None:
                rows.append({"backend": name, "note": backend.note})
                continue
            x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
            network = fps_stats(time_backend(backend, x, args.warmup, args.runs))
            row = {"backend": name, "note": backend.note, "network": network}
            for mode, pipeline, realtime in MODES:
                folder = Path(tmp) / f"{name}_{mode}"
                folder.mkdir()
                cap = open_capture(video, "video")
                try:
                    frames = capture_frames(cap, None, args.fps)
                    sink = sink_for(args.output, folder, args.fps, predictor.max_depth)
                    row[mode] = run_frames(
                        frames=frames, predictor=predictor, sink=sink, pipeline=pipeline, realtime=realtime,
                        at_network=args.output == "bag",
                    )  # fmt: skip
                finally:
                    cap.release()
            rows.append(row)
    best = max((r["network"]["mean"] for r in rows if "network" in r), default=None)
    interval_ms = 1000.0 / args.fps
    for r in rows:
        for mode in ("sync", "pipelined", "live"):
            if mode in r and best:
                r[mode]["e2e_over_best_network"] = round(r[mode]["end_to_end_fps"] / best, 3)
                r[mode]["p99_frame_intervals"] = round(r[mode]["latency_ms"]["p99"] / interval_ms, 2)
    report |= {"best_network_fps": best, "rows": rows}
    print_table(report)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out}")
    to_ledger(args.ledger, report)


def print_table(report: dict) -> None:
    best = report["best_network_fps"]
    cpu, size = report["machine"].get("cpu"), report["network_size"]
    print(f"{cpu}: network at {size}, best network-alone fps {best and round(best, 1)}")
    heads = ("e2e fps", "/best", "p50 ms", "p99 ms", "frames", "drop", "net fps")
    print(f"{'backend':28s} {'mode':9s} " + " ".join(f"{h:>8s}" for h in heads))
    for r in report["rows"]:
        if "network" not in r:
            print(f"{r['backend']:28s} {r['note']}")
            continue
        print(f"{r['backend']:28s} {'network':9s} {r['network']['mean']:8.2f}")
        for mode in ("sync", "pipelined", "live"):
            m = r[mode]
            lat = m["latency_ms"]
            values = (m["end_to_end_fps"], m.get("e2e_over_best_network", 0), lat["p50"], lat["p99"])
            counts = (m["frames"], m["dropped"])
            print(
                f"{'':28s} {mode:9s} " + " ".join(f"{v:8.2f}" for v in values) + " "
                + " ".join(f"{c:8d}" for c in counts) + f" {m['network_fps']:8.1f}"
            )  # fmt: skip


if __name__ == "__main__":
    main()

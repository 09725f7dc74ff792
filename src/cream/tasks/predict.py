"""The depth demo: `python predict.py ckpt=PATH input=IMAGE|FOLDER|VIDEO|CAMERA_INDEX|BAG`.

Images (one, or a folder's) -> <stem>_depth.png (16-bit, metres x depth_scale; the scale is in
depth_scale.json) and <stem>_jet.png; a folder holding a.png and a.jpg is refused (one output name for
both). A video file or camera -> depth.mp4: RGB | jet depth side by side, with the camera-to-depth frame
rate drawn on each frame (Fig. 1). A ROS bag (.bag, a ROS 2 bag folder, .db3, .mcap) -> a bag
(output=file.mcap, file.bag or a folder) of 32FC1 depth in metres and its CameraInfo
(cream.runtime.bag_writer). Decode, the
network and writing overlap (cream.runtime.stream; pipeline=false: one after another), a live source drops
frames rather than falls behind (realtime); predict.json and one line give fps and latency. Headless.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from cream.data.readers import DEFAULT_MAX_PIXELS, IMAGE_EXTS
from cream.errors import CreamError
from cream.io import atomic_write_json, not_regular
from cream.pose.orbslam import depth_factor
from cream.runtime.backends import BACKENDS
from cream.runtime.bag_writer import predict_bag
from cream.runtime.frame_io import folder_images, open_capture, predict_images, predict_video
from cream.runtime.predictor import UNTRAINED, load_predictor
from cream.runtime.timing import summary
from cream.settings.deploy import predict_settings

log = logging.getLogger(__name__)
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
BAG_EXTS = (".bag", ".db3", ".mcap")


def input_kind(value: Any) -> str:
    """camera, video, folder or image; a missing path fails with one line."""
    text = str(value)
    if text.isdigit():
        return "camera"
    path = Path(text)
    problem = not_regular(path, "input ")  # a FIFO or a device would block its reader, not be "not found"
    if problem and not path.is_dir():
        raise CreamError(problem)
    if path.is_dir():
        return "bag" if (path / "metadata.yaml").is_file() else "folder"
    if not path.is_file():
        raise CreamError(
            f"input not found: {path} (give an image, a folder of images, a video file or a camera index)"
        )
    if path.suffix.lower() in VIDEO_EXTS:
        return "video"
    if path.suffix.lower() in IMAGE_EXTS:
        return "image"
    if path.suffix in BAG_EXTS:
        return "bag"
    raise CreamError(
        f"input {path}: unknown file type '{path.suffix}' "
        f"(images: {', '.join(IMAGE_EXTS)}; videos: {', '.join(VIDEO_EXTS)}; bags: {', '.join(BAG_EXTS)})"
    )


def predict(cfg: DictConfig) -> dict[str, Any]:
    s = predict_settings(cfg)
    kind = input_kind(s.input)
    if s.realtime and kind in ("image", "folder"):
        raise CreamError(
            f"realtime=true plays a camera, a video or a bag at its own rate; {kind} input {s.input} has "
            "none: leave realtime unset"
        )
    out = Path(s.run_dir if kind == "bag" else s.out)  # a bag input: output names the bag, not a folder
    cap = open_capture(s.input, kind) if kind in ("camera", "video") else None  # fail before loading
    paths = folder_images(Path(s.input)) if kind == "folder" else [Path(s.input)]
    target = Path(s.output) if s.output else out / "depth.mcap"  # a bag input's output bag
    if kind == "bag" and target.exists():  # before the network loads
        raise CreamError(
            f"output {target} exists: remove it or name another output (bags are not overwritten)"
        )
    predictor = load_predictor(s.ckpt, backend=s.backend, work_dir=out, log_dir=s.log_dir, backends=BACKENDS)
    scale = depth_factor(predictor.max_depth) if s.depth_scale is None else s.depth_scale
    if predictor.max_depth * scale > 65535:
        raise CreamError(
            f"depth_scale={scale:g} overflows 16 bits at the depth cap {predictor.max_depth:g} m: "
            f"use at most {65535 / predictor.max_depth:.0f}"
        )
    jet_max = float(s.jet_max or predictor.max_depth)
    info: dict[str, Any] = {
        "input": s.input,
        "kind": kind,
        "network": predictor.label,
        "backend": predictor.backend,
    }
    max_pixels = s.max_image_pixels if s.pixel_cap_given else DEFAULT_MAX_PIXELS
    if kind == "bag":
        topics = (s.bag_topic, s.depth_topic, s.camera_info_topic)
        info |= predict_bag(
            source=s.input, target=target, predictor=predictor, topics=topics, max_frames=s.max_frames,
            pipeline=s.pipeline, realtime=s.realtime, max_pixels=max_pixels,
        )  # fmt: skip
    elif cap is not None:
        live = kind == "camera"
        info |= predict_video(cap, settings=s, out=out, predictor=predictor, jet_max=jet_max, live=live)
    else:
        info |= predict_images(
            paths, out=out, predictor=predictor, scale=scale, jet_max=jet_max, max_pixels=max_pixels,
            pipeline=s.pipeline,
        )  # fmt: skip
        info["images"], info["depth_scale"] = info["frames"], scale
        atomic_write_json(
            out / "depth_scale.json",
            {
                "depth_scale": scale,
                "meaning": "metres = PNG value / depth_scale; 0 = no depth",
                "network": predictor.label,
            },
        )
    if predictor.label == UNTRAINED:
        info["warning"] = UNTRAINED
    atomic_write_json(out / "predict.json", info)
    print(summary(info))
    print(
        f"wrote {target if kind == 'bag' else out}"
        + (f" ({UNTRAINED})" if predictor.label == UNTRAINED else "")
    )
    return info

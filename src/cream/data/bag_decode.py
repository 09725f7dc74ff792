"""Image payloads of ROS messages as arrays: sensor_msgs/Image and sensor_msgs/CompressedImage (colour and
compressedDepth) to (H,W,3) uint8 RGB or (H,W) float32 metres, and CameraInfo to K and its distortion.

Pure numpy and OpenCV: the message objects come from rosbags' deserialiser (ROS 1 and ROS 2 field names both).
Depth follows REP 118: 16UC1 is millimetres, 32FC1 metres; 0, NaN and inf are "no depth".
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from cream.data.readers import SampleError, check_pixels, header_size

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")  # mono16 is 16UC1 under another name
COMPRESSED_COLOUR = ("jpeg", "jpg", "png")
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial")  # OpenCV's k1 k2 p1 p2 k3 [k4 k5 k6]
MM = np.float32(1000.0)  # 16UC1 value / MM = metres (REP 118)
COMPRESSED_DEPTH_HEADER = 12  # compressed_depth_image_transport's ConfigHeader: int32 format, float32 a, b


def field(msg: Any, name: str) -> Any:
    """A field under its ROS 2 name, or its ROS 1 capitalised one (CameraInfo's K, D)."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def stamp_ns(msg: Any) -> int:
    """The header stamp in nanoseconds (ROS 1 and ROS 2 time types)."""
    t = msg.header.stamp
    sec = getattr(t, "sec", None)
    return int(t.secs if sec is None else sec) * 1_000_000_000 + int(
        getattr(t, "nanosec", None) or getattr(t, "nsecs", 0)
    )


def image_kind(msg: Any) -> str:
    """'colour', 'depth' or the encoding cream cannot read (named, for the message)."""
    fmt = getattr(msg, "format", None)
    if fmt is not None:  # CompressedImage
        text = str(fmt).lower()
        if "compresseddepth" in text:
            return "depth"
        return "colour" if any(k in text for k in COMPRESSED_COLOUR) else f"format '{fmt}'"
    enc = str(msg.encoding)
    if enc in COLOUR_ENCODINGS:
        return "colour"
    return "depth" if enc in DEPTH_ENCODINGS else f"encoding '{enc}'"


def _raw(msg: Any, dtype: np.dtype, channels: int) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    data = np.asarray(msg.data, np.uint8)
    row = w * channels * dt.itemsize
    if step < row or data.size < step * h:
        raise SampleError(f"image message of {w}x{h} holds {data.size} bytes (step {step}): it is truncated")
    rows = data[: step * h].reshape(h, step)[:, :row]
    out = np.ascontiguousarray(rows).view(dt).reshape(h, w, channels)
    return out.astype(dt.newbyteorder("="), copy=False)


def check_message_pixels(msg: Any, where: str, max_pixels: int | None) -> None:
    """A message whose image is larger than dataset.max_image_pixels is refused before it is decoded: an
    Image by its width and height, a CompressedImage by its JPEG / PNG header (compressedDepth: after its
    12 bytes)."""
    if max_pixels is None:
        return
    if hasattr(msg, "format"):
        skip = COMPRESSED_DEPTH_HEADER if "compresseddepth" in str(msg.format).lower() else 0
        size = header_size(bytes(msg.data[skip:]))
    else:
        size = int(msg.width), int(msg.height)
    if size is not None:
        check_pixels(*size, where, max_pixels, each=" a frame")


def decode_colour(msg: Any, where: str, max_pixels: int | None = None) -> np.ndarray:
    """(H,W,3) uint8 RGB of a colour Image or CompressedImage; `where` names the topic in messages; a frame
    of more than `max_pixels` is refused before decoding."""
    kind = image_kind(msg)
    if kind != "colour":
        what = "depth" if kind == "depth" else kind
        raise SampleError(
            f"{where}: {what} is not a colour image cream reads (Image: {', '.join(COLOUR_ENCODINGS)}; "
            "CompressedImage: jpeg, png)"
        )
    check_message_pixels(msg, where, max_pixels)
    if hasattr(msg, "format"):
        img = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise SampleError(f"{where}: a corrupt {msg.format} CompressedImage")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = str(msg.encoding)
    if enc == "mono8":
        return np.repeat(_raw(msg, np.uint8, 1), 3, axis=2)
    img = _raw(msg, np.uint8, 4 if enc.endswith("a8") else 3)[..., :3]
    return np.ascontiguousarray(img[..., ::-1] if enc.startswith("bgr") else img)


def _compressed_depth(msg: Any, where: str) -> np.ndarray:
    """compressed_depth_image_transport: a 12-byte header, then a PNG of 16UC1 millimetres, or of quantised
    inverse depth for 32FC1 (metres = a / (value - b), 0 = no depth)."""
    data = bytes(msg.data)
    fmt = str(msg.format)
    if len(data) <= COMPRESSED_DEPTH_HEADER:
        raise SampleError(f"{where}: compressedDepth message of {len(data)} bytes is truncated")
    _, a, b = struct.unpack("<iff", data[:COMPRESSED_DEPTH_HEADER])
    png = cv2.imdecode(np.frombuffer(data[COMPRESSED_DEPTH_HEADER:], np.uint8), cv2.IMREAD_UNCHANGED)
    if png is None or png.dtype != np.uint16 or png.ndim != 2:
        raise SampleError(f"{where}: compressedDepth payload is not a 16-bit PNG ({fmt})")
    if fmt.startswith("32FC1"):
        value = png.astype(np.float32)
        with np.errstate(divide="ignore"):
            depth = np.float32(a) / (value - np.float32(b))
        depth[png == 0] = 0.0
        return depth.astype(np.float32)
    if not fmt.startswith(("16UC1", "mono16")):
        raise SampleError(f"{where}: compressedDepth format '{fmt}' is not 16UC1 or 32FC1")
    return png.astype(np.float32) / MM


def decode_depth(msg: Any, where: str, max_pixels: int | None = None) -> np.ndarray:
    """(H,W) float32 metres of a depth Image (16UC1 mm, 32FC1 m) or compressedDepth; 0 where no depth; a
    frame of more than `max_pixels` is refused before decoding."""
    kind = image_kind(msg)
    if kind != "depth":
        what = "a colour image" if kind == "colour" else kind
        raise SampleError(
            f"{where}: {what} is not a depth image cream reads (Image: {', '.join(DEPTH_ENCODINGS)}; "
            "CompressedImage: compressedDepth)"
        )
    check_message_pixels(msg, where, max_pixels)
    if hasattr(msg, "format"):
        depth = _compressed_depth(msg, where)
    elif str(msg.encoding) == "32FC1":
        depth = _raw(msg, np.float32, 1)[..., 0].copy()
    else:
        depth = _raw(msg, np.uint16, 1)[..., 0].astype(np.float32) / MM
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A CameraInfo: K (3,3) and OpenCV's distortion vector at width x height (None: no distortion)."""

    K: np.ndarray
    dist: np.ndarray | None
    width: int
    height: int
    frame_id: str = ""


def camera_of(msg: Any, where: str) -> Camera:
    """The intrinsics of a CameraInfo; a distortion model other than plumb_bob (or rational_polynomial) with
    non-zero coefficients is refused in one line."""
    K = np.asarray(field(msg, "k"), np.float64).reshape(3, 3)
    if not (np.isfinite(K).all() and K[0, 0] > 0 and K[1, 1] > 0):
        raise SampleError(f"{where}: CameraInfo K {K.ravel().tolist()} is not a calibrated camera matrix")
    d = np.asarray(field(msg, "d"), np.float64).ravel()
    model = str(msg.distortion_model)
    dist = None
    if d.size and np.any(d != 0):
        if model not in DISTORTION_MODELS:
            raise SampleError(
                f"{where}: distortion model '{model}' is not one cream undistorts "
                f"({', '.join(DISTORTION_MODELS)}): rectify the images first (image_proc), or set "
                "dataset.intrinsics=[fx,fy,cx,cy] to use them as they are"
            )
        dist = d
    return Camera(
        K=K, dist=dist, width=int(msg.width), height=int(msg.height), frame_id=str(msg.header.frame_id)
    )


def undistort(rgb: np.ndarray, depth: np.ndarray | None, cam: Camera) -> tuple[np.ndarray, np.ndarray | None]:
    """Colour (bilinear) and depth (nearest: no depth between an edge's two sides) undistorted to K itself."""
    if cam.dist is None:
        return rgb, depth
    h, w = rgb.shape[:2]
    maps = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K, (w, h), cv2.CV_32FC1)
    rgb = cv2.remap(rgb, *maps, cv2.INTER_LINEAR)
    if depth is not None:
        depth = cv2.remap(depth, *maps, cv2.INTER_NEAREST, borderValue=0.0)
    return rgb, depth

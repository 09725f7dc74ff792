"""Readers for the files real datasets ship (images, depth maps, text lists), each failing with one line."""

from __future__ import annotations

import io
import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cream.errors import CreamError
from cream.io import not_regular, read_regular

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".ppm", ".bmp")
DEPTH_EXTS = (".png", ".tif", ".tiff", ".npy")
# dataset.max_image_pixels where a config has none: a 8660x5773 frame (150 MB decoded); a 400 KB PNG of
# 20000x20000 would otherwise decode to 1.2 GB
DEFAULT_MAX_PIXELS = 50_000_000
PIXELS_KEY = "dataset.max_image_pixels"


class SampleError(CreamError):
    """A sample that cannot be read. DataLoader workers re-raise an exception as `type(msg)` with the whole
    traceback as msg; this type takes back its own one-line message, so the user still sees one line."""

    def __init__(self, msg: str) -> None:
        if msg.startswith("Caught ") and "Traceback" in msg:
            last = msg.strip().splitlines()[-1]
            msg = last.split(": ", 1)[1] if ": " in last else last
        super().__init__(msg)


def require_root(root: str | Path, dataset: str, layout: str) -> Path:
    """The dataset folder, or one line naming it and the layout expected there."""
    path = Path(root)
    if not path.is_dir():
        raise CreamError(f"{dataset} root not found: {path} (expected {layout}); set dataset.root=<folder>")
    return path


def require_file(path: str | Path, what: str, hint: str = "") -> Path:
    path = Path(path)
    problem = not_regular(path, f"{what} ")
    if problem:
        raise CreamError(problem)
    if not path.is_file():
        raise CreamError(f"{what} not found: {path}" + (f" ({hint})" if hint else ""))
    return path


def pixel_cap(cfg: Any) -> int | None:
    """dataset.max_image_pixels of a dataset config (the default where it has none; null: no cap)."""
    return cfg.get("max_image_pixels", DEFAULT_MAX_PIXELS)


def header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) an encoded image declares, from its header alone (PIL reads no pixels in open);
    None where PIL does not know the format (OpenCV then decides)."""
    from PIL import Image

    limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # PIL's own bomb check would warn or raise before the size is known
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as img:
                return img.size
    except Exception:  # noqa: BLE001 (any header PIL cannot parse: OpenCV's decoder gives the verdict)
        return None
    finally:
        Image.MAX_IMAGE_PIXELS = limit


def check_pixels(
    width: int, height: int, path: str, max_pixels: int | None, what: str = "", each: str = ""
) -> None:
    """An image (or a video's frame: `each` " a frame") larger than dataset.max_image_pixels is refused
    before it is decoded."""
    if max_pixels is not None and width * height > max_pixels:
        raise SampleError(
            f"{what}{path} is {width}x{height} pixels{each} ({width * height / 1e6:.1f} MP decoded), more "
            f"than {PIXELS_KEY}={max_pixels}: downscale it, or raise {PIXELS_KEY} (memory: about 3 bytes a "
            "pixel)"
        )


def _read_raw(path: str | Path, flags: int, max_pixels: int | None = None) -> np.ndarray:
    path = str(path)
    problem = not_regular(path)
    if problem:
        raise SampleError(problem)
    if not os.path.isfile(path):
        raise SampleError(f"missing file: {path}")
    try:
        data = read_regular(path)  # bytes + imdecode: paths with any characters work
    except OSError as err:
        raise SampleError(f"cannot read {path}: {err.strerror or err}") from None
    size = header_size(data) if max_pixels is not None else None
    if size is not None:
        check_pixels(*size, path, max_pixels)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flags) if data else None
    if img is None:
        raise SampleError(f"corrupt or unreadable image: {path}")
    return img


def read_rgb(path: str | Path, max_pixels: int | None = None) -> np.ndarray:
    """(H,W,3) uint8 RGB; grey images are expanded, 16-bit colour is scaled down. An image of more than
    `max_pixels` (dataset.max_image_pixels) is refused from its header, before it is decoded."""
    img = _read_raw(path, cv2.IMREAD_UNCHANGED, max_pixels)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2)
    if img.dtype != np.uint8 or img.shape[2] not in (3, 4):
        raise SampleError(f"unsupported colour image {path}: dtype {img.dtype}, shape {img.shape}")
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def read_depth(
    path: str | Path, scale: float, invalid: float | None = 0.0, max_pixels: int | None = None
) -> np.ndarray:
    """Depth (H,W) float32 metres = stored value / scale; 0 where the stored value is `invalid` or not finite.

    PNGs must be 16-bit: an 8-bit PNG is a visualisation, not a depth map, and would silently give depths
    in 1/scale steps up to 255/scale. An image larger than `max_pixels` is refused before decoding (a .npy
    holds its pixels raw: its size on disk is its size in memory).
    """
    path = str(path)
    if path.endswith(".npy"):
        problem = not_regular(path)
        if problem:
            raise SampleError(problem)
        if not os.path.isfile(path):
            raise SampleError(f"missing file: {path}")
        try:
            raw = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as err:
            raise SampleError(f"corrupt depth file {path}: {err}") from None
        if raw.ndim == 3 and raw.shape[-1] == 1:
            raw = raw[..., 0]
    else:
        raw = _read_raw(path, cv2.IMREAD_UNCHANGED, max_pixels)
        if path.lower().endswith(".png") and raw.dtype != np.uint16:
            raise SampleError(
                f"depth PNG {path} is {'8-bit' if raw.dtype == np.uint8 else raw.dtype.name}, "
                "expected 16-bit (uint16): is this a colour-mapped preview instead of the depth map?"
            )
    if raw.ndim != 2:
        raise SampleError(f"depth map {path} has shape {raw.shape}, expected one channel (H,W)")
    depth = raw.astype(np.float32)
    bad = ~np.isfinite(depth)
    if invalid is not None:
        bad |= raw == invalid
    depth /= np.float32(scale)
    depth[bad] = 0.0
    return depth


def check_same_size(rgb: np.ndarray, depth: np.ndarray, rgb_path: str, depth_path: str) -> None:
    if rgb.shape[:2] != depth.shape[:2]:
        raise SampleError(
            f"RGB {rgb_path} is {rgb.shape[1]}x{rgb.shape[0]} but depth {depth_path} is "
            f"{depth.shape[1]}x{depth.shape[0]}: they must be registered at one resolution"
        )


def read_text(path: str | Path, what: str = "text file") -> str:
    """The whole file as UTF-8 text; bytes that are not UTF-8 are one line naming the file and line."""
    path = Path(path)
    try:
        data = read_regular(path, f"{what} ")
    except OSError as err:
        raise CreamError(f"cannot read {what} {path}: {err.strerror or err}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise CreamError(
            f"{path}:{line}: byte 0x{data[err.start]:02x} is not UTF-8 text: is this the right file "
            f"(a {what}), and is it whole? Re-download it or save it as UTF-8 text"
        ) from None


def text_lines(path: str | Path, what: str = "list file") -> Iterator[tuple[int, list[str]]]:
    """(line number, whitespace-split fields) of a text list, skipping blank and '#' comment lines."""
    path = require_file(path, what)
    for number, line in enumerate(read_text(path, what).splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            yield number, stripped.split()


def list_error(path: str | Path, line: int, problem: str, expected: str) -> CreamError:
    return CreamError(f"{path}:{line}: {problem}; expected lines like '{expected}'")


def numbers(
    path: str | Path,
    line: int,
    fields: list[str],
    expected: str,
    count: int | tuple[int, ...] | None = None,
    finite: bool = True,
    what: str = "value",
    first: int = 1,
) -> list[float]:
    """The fields of one text line as floats, strictly: a field that is not a number, the wrong number of
    fields (`count`) or, where `finite`, nan/inf is a CreamError naming the file, the 1-based line and the
    field (numbered from `first`), with an example line. Every numeric reader of dataset and pose files
    goes through this one parser."""
    counts = (count,) if isinstance(count, int) else count
    if counts is not None and len(fields) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise list_error(path, line, f"{len(fields)} fields instead of {want}", expected)
    out = []
    for k, field in enumerate(fields, start=first):
        try:
            value = float(field)
        except ValueError:
            raise list_error(path, line, f"field {k} '{field}' is not a number", expected) from None
        if finite and not math.isfinite(value):
            raise list_error(
                path, line, f"field {k} is {field}: every {what} must be a finite number", expected
            )
        out.append(value)
    return out

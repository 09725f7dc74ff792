"""Running a network: DepthPredictor, the one predictor of eval, predict, slam, bench and prune, with a batch
entry (tensors at the network's size) and a frame entry (a whole uint8 frame, resized to the network's
training resolution and back) on any backend: `torch` (the module as trained, on its device, whole batches:
eval's default), the folded torch backends, ONNX Runtime, OpenVINO, CUDA. One flip rule and one bf16 rule
(cream.runtime.backends.flip_mean, depth_of) for all of them."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from cream.errors import CreamError
from cream.export.onnx_cache import exported_onnx
from cream.export.onnx_export import ExportInfo, onnx_file, weights_sha256
from cream.io import file_hash
from cream.models import Student
from cream.registry import Registry
from cream.runtime.backends import (
    FRAME_BACKENDS,
    GRAPH,
    ONNX_BACKENDS,
    PRECISION,
    Backend,
    BackendKind,
    Pending,
    depth_of,
    features_of,
    flip_mean,
    make_backend,
)
from cream.runtime.checkpoint import TrainedRun, load_trained, resolve_ckpt

log = logging.getLogger(__name__)
UNTRAINED = "untrained Student (ckpt=null): smoke test only, the depth is meaningless"


@dataclass(kw_only=True)
class DepthPredictor:
    """A network and how to run it: every setting by keyword (DepthPredictor(net=..., min_depth=...))."""

    net: nn.Module
    min_depth: float
    max_depth: float
    label: str  # the checkpoint path, or UNTRAINED
    height: int | None = (
        None  # the network's input size; None: the frame's own, rounded down to multiples of 8
    )
    width: int | None = None
    backend: str = "torch_fp32"  # one of FRAME_BACKENDS: what runs the network
    work_dir: Path | None = None  # ONNX files of the ONNX-reading backends land in work_dir/onnx, keyed by
    # the weights, the checkpoint file and the export settings (cream.export.onnx_cache)
    dataset: dict[str, Any] | None = None  # the checkpoint's dataset: int8 calibrates on its training images
    calib_images: int = 64  # int8 calibration images (0: none, the backend then says it is skipped)
    opset: int = 17  # of the ONNX file the ONNX-reading backends load
    threads: int = 0  # 0: the backend's default
    info: Any = None  # the ExportInfo its ONNX files record (None: the checkpoint path only)
    device: torch.device | None = None  # backend=torch: where the module runs (None: the CPU)
    precision: str = "fp32"  # backend=torch: fp32 or bf16 (the body in bf16, the solver in fp32)
    channels_last: bool = False  # backend=torch: NHWC memory layout
    calib_cache: dict = field(default_factory=dict, repr=False)  # (h, w) -> int8 calibration batch; shareable
    _runners: dict = field(default_factory=dict, repr=False)  # (h, w) -> Backend
    _keys: dict = field(default_factory=dict, repr=False)  # the export key's hashes, shared by on()'s copies

    def __post_init__(self) -> None:
        if self.backend == "torch":
            self.device = self.device or torch.device("cpu")
            self.net = self.net.eval().to(self.device)
            if self.channels_last:
                self.net.to(memory_format=torch.channels_last)

    def network_size(self, h: int, w: int) -> tuple[int, int]:
        """(H, W) the network runs at for a frame of h x w."""
        return self.height or max(8, h // 8 * 8), self.width or max(8, w // 8 * 8)

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray, *, at_network: bool = False) -> np.ndarray:
        """(H,W,3) uint8 RGB -> (H,W) float32 metres, clipped to the training dataset's caps; `at_network`:
        at the network's resolution (network_size) instead of the frame's."""
        x = self._input_of(rgb)
        return self._depth_of(self.runner(*x.shape[-2:])(x), rgb.shape, at_network)

    @torch.no_grad()
    def start(self, rgb: np.ndarray, *, at_network: bool = False) -> Pending:
        """The frame entry without waiting: on a backend with several frames in flight (the _stream ones) the
        frame is started and its Pending collected later, in order; on any other it runs now. The depth is
        the same as __call__'s, bit for bit."""
        x = self._input_of(rgb)
        backend = self.backend_for(*x.shape[-2:])
        if backend.start is None:
            depth = self._depth_of(self.runner(*x.shape[-2:])(x), rgb.shape, at_network)
            return Pending(lambda: depth)
        job = backend.start(x)
        return Pending(lambda: self._depth_of(job.result(), rgb.shape, at_network), job.done)

    def frames_in_flight(self, h: int, w: int) -> int:
        """How many frames of h x w start() may have in the network at once (1: one at a time)."""
        backend = self.backend_for(*self.network_size(h, w))
        return backend.in_flight if backend.start is not None else 1

    def _input_of(self, rgb: np.ndarray) -> np.ndarray:
        """(1,3,H,W) float32 in [0, 1] at the network's size."""
        size = self.network_size(*rgb.shape[:2])[::-1]
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(small.transpose(2, 0, 1), np.float32)[None] / np.float32(255.0)

    def _depth_of(self, out: np.ndarray, shape: tuple[int, ...], at_network: bool) -> np.ndarray:
        pred = np.asarray(out[0, 0], np.float32)
        if not at_network:
            pred = cv2.resize(pred, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
        return np.clip(pred, self.min_depth, self.max_depth).astype(np.float32)

    def _input(self, image: torch.Tensor) -> torch.Tensor:
        x = image.to(self.device, non_blocking=True)
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def features(self, image: torch.Tensor) -> torch.Tensor:
        """backend=torch: the penultimate tensor (B,C,H,W) as float32 (no flip TTA: a per-view quantity)."""
        if self.backend != "torch":
            raise CreamError(f"the penultimate tensor is read in PyTorch: backend={self.backend} has none")
        return features_of(self.net, self._input(image), self.precision == "bf16")

    def batch(self, image: torch.Tensor, flip: bool = False) -> torch.Tensor:
        """(B,3,h,w) in [0, 1] at the network's resolution -> (B,1,h,w) metres float32: backend=torch on its
        device, whole batches; any other image by image at batch 1 (static shapes), on the CPU. flip: flip
        TTA by the one rule (backends.flip_mean)."""
        if self.backend == "torch":
            bf16 = self.precision == "bf16"
            depth = lambda x: depth_of(self.net, self._input(x), bf16)  # noqa: E731
            return flip_mean(depth, image) if flip else depth(image)
        run = self.runner(*image.shape[-2:])

        def images(x: torch.Tensor) -> torch.Tensor:
            x = x.detach().cpu().float().numpy()
            return torch.from_numpy(np.concatenate([run(x[i : i + 1]) for i in range(len(x))]))

        return flip_mean(images, image) if flip else images(image)

    def runner(self, h: int, w: int) -> Callable[[np.ndarray], np.ndarray]:
        """The backend's run for one input size: (1,3,h,w) float32 in [0, 1] -> (1,1,h,w) metres."""
        backend = self.backend_for(h, w)
        if backend.run is None:
            raise CreamError(f"backend={self.backend}: {backend.note.removeprefix('skipped: ')}")
        return backend.run

    def on(self, backend: str) -> DepthPredictor:
        """The same network and settings on another backend (sharing the int8 calibration batches)."""
        return replace(self, backend=backend, _runners={})

    def backend_for(self, h: int, w: int) -> Backend:
        """The backend for one input size, built on first use (static ONNX shapes: one per size); bench.py
        times and scores these same objects."""
        if (h, w) not in self._runners:
            self._runners[(h, w)] = self._build(h, w)
        return self._runners[(h, w)]

    def _build(self, h: int, w: int) -> Backend:
        from cream.export.calibration import calibration_batch  # Lightning's data stack: int8 only

        if self.backend == "torch":
            run = lambda x: self.batch(torch.from_numpy(x)).cpu().numpy()  # noqa: E731
            return Backend(name="torch", precision=self.precision, run=torch.no_grad()(run))

        calib = None
        if PRECISION[self.backend] == "int8" and self.calib_images > 0:
            if self.dataset is None:
                raise CreamError(
                    f"backend={self.backend} calibrates on the checkpoint's training images: give a train.py "
                    "checkpoint (ckpt=PATH), or use backend=openvino_bf16"
                )
            if (h, w) not in self.calib_cache:
                self.calib_cache[(h, w)] = calibration_batch(
                    self.dataset, self.calib_images, h, w, split="train"
                )
            calib = self.calib_cache[(h, w)]
        graph = GRAPH[self.backend]
        onnx_path = onnx_file(Path(self.work_dir or ".") / "onnx", h, w, graph)
        data = None  # torch and CUDA run the module
        if self.backend in ONNX_BACKENDS:
            if "weights" not in self._keys:
                self._keys["weights"] = weights_sha256(self.net)
            info, weights = self.export_info(), self._keys["weights"]
            data = exported_onnx(self.net, h, w, onnx_path, self.opset, info, graph, weights=weights)
        backend = make_backend(self.backend, self.net, onnx_path, self.threads, calib, data)
        log.info("depth by %s at %dx%d", self.backend, w, h)
        return backend

    def export_info(self) -> ExportInfo:
        """What the ONNX files record: `info`, or the checkpoint `label` names, with its file's sha256."""
        info = self.info or ExportInfo(checkpoint=self.label)
        if info.checkpoint_sha256 is None and info.checkpoint and Path(info.checkpoint).is_file():
            if "checkpoint" not in self._keys:
                self._keys["checkpoint"] = file_hash(info.checkpoint)
            info = replace(info, checkpoint_sha256=self._keys["checkpoint"])
        return info


def load_predictor(
    ckpt: str | None,
    max_depth: float = 10.0,
    backend: str = "torch_fp32",
    work_dir: Path | None = None,
    log_dir: str | Path = "logs",
    backends: Registry[BackendKind] = FRAME_BACKENDS,
) -> DepthPredictor:
    """From a train.py checkpoint (PATH or latest: its dataset's resolution and caps), or (None) an untrained
    Student for smoke tests (run at the frame's own size, so tests on tiny frames stay fast). backend: one of
    `backends` (predict.py: every backend, the _stream ones too)."""

    backends.lookup(backend)
    ckpt = resolve_ckpt(ckpt, log_dir)
    if ckpt is None:
        log.warning("using an %s", UNTRAINED)
        torch.manual_seed(0)
        net = Student().eval()
        return DepthPredictor(
            net=net, min_depth=1e-3, max_depth=max_depth, label=UNTRAINED, backend=backend, work_dir=work_dir
        )
    return predictor_for(load_trained(ckpt), backend, work_dir)


def predictor_for(
    run: TrainedRun, backend: str, work_dir: Path | None, at_own_size: bool = True
) -> DepthPredictor:
    """A trained run's DepthPredictor: its dataset's caps (and input size, unless at_own_size=False: the
    caller's tensors are already at the size to run) and training images for int8 calibration."""
    d = run.config["dataset"]
    try:
        size = (int(d["height"]), int(d["width"]), float(d["min_depth"]), float(d["max_depth"]))
    except (KeyError, TypeError, ValueError) as err:
        raise CreamError(
            f"checkpoint {run.path}: config.dataset lacks a number for height, width, min_depth or max_depth "
            f"({type(err).__name__}: {err})"
        ) from None
    if not at_own_size:
        size = (None, None, *size[2:])
    info = ExportInfo(
        regime=run.regime,
        dataset=d.get("name"),
        checkpoint=str(run.path),
        min_depth=size[2],
        max_depth=size[3],
    )
    height, width, min_depth, max_depth = size
    return DepthPredictor(
        net=run.net, height=height, width=width, min_depth=min_depth, max_depth=max_depth,
        label=str(run.path), backend=backend, work_dir=work_dir, dataset=dict(d), info=info,
    )  # fmt: skip


def torch_predictor(
    net: nn.Module, device: torch.device, precision: str, channels_last: bool, label: str = "torch"
) -> DepthPredictor:
    """eval's default: the module as trained (BN not folded) on `device`, whole batches, `precision` fp32
    or bf16; its batch() and features() are what scoring, the figures and the diagnostics read."""
    return DepthPredictor(
        net=net, min_depth=0.0, max_depth=float("inf"), label=label, backend="torch", device=device,
        precision=precision, channels_last=channels_last,
    )  # fmt: skip

"""One runtime for trained networks: resolving and loading checkpoints (checkpoint: `ckpt` = PATH, latest or
null in every command, weights only, the architecture, input size, caps and dataset travel with the file;
resolve_student for export and bench), running them (predictor: Predictor for batches, DepthPredictor for
frames on any backend; backends: PyTorch, ONNX Runtime, OpenVINO), streaming frames through them (stream:
reader, network and writer overlapped; frame_io: predict.py's videos, cameras and images) and timing them
(timing: fps, rooflines)."""

__all__ = [
    # the modules other packages may import (cream.runtime.<module>); any other module is the package's own
    "backends",
    "bag_writer",
    "bench_report",
    "checkpoint",
    "checkpoint_io",
    "frame_io",
    "predictor",
    "stream",
    "teachers",
    "timing",
    "trainer_setup",
]

"""One runtime for trained networks: resolving and loading checkpoints (checkpoint: `ckpt` = PATH, latest or
null in every command, weights only, the architecture, input size, caps and dataset travel with the file;
resolve_student for export and bench), running them (predictor: Predictor for batches, DepthPredictor for
frames on any backend; backends: PyTorch, ONNX Runtime, OpenVINO) and timing them (timing: fps, rooflines)."""

__all__ = [
    # the modules other packages may import (cream.runtime.<module>); any other module is the package's own
    "backends",
    "bag_writer",
    "bench_report",
    "checkpoint",
    "checkpoint_io",
    "predictor",
    "teachers",
    "timing",
    "trainer_setup",
]

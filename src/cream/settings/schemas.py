"""Typed schemas of the risky config groups, registered in Hydra's ConfigStore.

Each file of conf/regime, conf/hardware and conf/dataset names its schema first in its defaults list
(`/schema@_here_: regime`, `/schema/dataset@_here_: nyu`; conf/slam.yaml its `slam` node's, `/schema@slam`),
so Hydra itself refuses a misspelt key or a wrongly typed value while it composes (cream.cli turns that into
one line listing the valid keys); the YAML files hold the values, the schemas only the types. The checks of
what types cannot say: cream.settings.checks and cream.settings.composed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from cream.settings.dataset_schemas import DATASET_SCHEMAS
from cream.settings.slam_keys import VocabularyParams


@dataclass(kw_only=True)
class StageOptim:
    """One stage's optimiser (a fresh Adam and StepLR per stage); null keeps the optim group's value."""

    lr: float | None = None
    weight_decay: float | None = None
    lr_step_epochs: int | None = None
    lr_gamma: float | None = None


@dataclass(kw_only=True)
class VideoConfig:
    """regime.video (video and video_kd): the windows of ordered frames and the self-supervised loss."""

    offsets: list[int] = field(default_factory=lambda: [-1, 1])  # source frames, relative to the target
    smoothness: float = 1e-3  # weight of the edge-aware smoothness of mean-normalised inverse depth
    poses: str = "net"  # net: a pose network trained with the student; given: the dataset's camera poses
    teacher_weight: float = 0.1  # video_kd: weight of the loss against the teacher's depth


@dataclass(kw_only=True)
class RegimeConfig:
    """Types only: conf/regime/<name>.yaml holds the values."""

    name: str = MISSING  # one of REGIMES
    epochs: int = MISSING  # epochs with the depth loss (for t and t_tr: the fine-tune stage, N2)
    tensor_epochs: int = MISSING  # epochs of tensor loss before the depth stage (t and t_tr only, N1)
    tensor_loss_weight: float = MISSING  # scale of the tensor loss (Eq. 2)
    distil_weight: float = 1.0  # kd: scale of the loss against the teacher's depth (the depth loss's is 1)
    distil_align: str = "none"  # kd: none (a metric teacher) or scale_shift (per image, a relative teacher)
    stage1: StageOptim = dataclasses.field(default_factory=StageOptim)  # the first stage's optimiser
    # the second stage's (t and t_tr only; a one-stage regime refuses values here); None in older runs
    stage2: StageOptim | None = dataclasses.field(default_factory=StageOptim)
    video: VideoConfig | None = None  # video and video_kd only (conf/regime/video.yaml sets it)


@dataclass(kw_only=True)
class HardwareConfig:
    """Types only: conf/hardware/<name>.yaml holds every value (a profile of your own copies one)."""

    name: str = MISSING
    kind: str = MISSING  # one of KINDS
    description: str = MISSING
    jetpack: str | None = MISSING  # JetPack release the profile assumes (Jetsons)
    l4t: str | None = MISSING  # L4T release of that JetPack
    tensorrt: str | None = MISSING  # TensorRT version the ONNX must be readable by (None: no TensorRT)
    opset: int = MISSING  # ONNX opset of the export
    graph: str = MISSING  # one of GRAPHS: the form of the network the ONNX files hold
    precisions: list[str] = MISSING
    dla_cores: int = MISSING  # DLA engines on the module (0: none)
    nvpmodel_mode: int | None = MISSING  # `nvpmodel -m` id to time in (read ids off /etc/nvpmodel.conf)
    nvpmodel_name: str | None = MISSING  # the mode's name in /etc/nvpmodel.conf, checked by the bundle
    resolutions: list[list[int]] = MISSING  # [H, W] pairs; Table V's are PAPER_RESOLUTIONS
    warmup_ms: int = MISSING  # trtexec --warmUp
    timed_runs: int = MISSING  # trtexec --iterations / bench.py timed runs (the paper: 50)
    workspace_mib: int = MISSING  # trtexec --memPoolSize=workspace:<MiB>


# The schema of slam.vocab: the frozen VocabularyParams' fields, in a class Hydra may merge overrides into (a
# frozen dataclass gives a read-only node).
VocabularySchema = dataclasses.make_dataclass(
    "VocabularySchema",
    [(f.name, f.type, field(default=f.default)) for f in dataclasses.fields(VocabularyParams)],
    kw_only=True,
)


@dataclass(kw_only=True)
class OrbOverrides:
    """slam.orb: ORBextractor values (OrbExtractor's fields); null keeps the one scaled to the frame size."""

    features: int | None = None
    scale_factor: float | None = None
    levels: int | None = None
    ini_fast: int | None = None
    min_fast: int | None = None


@dataclass(kw_only=True)
class SlamConfig:
    """Types of conf/slam.yaml's `slam` node (that file holds the values)."""

    backend: str = MISSING  # auto, or a key of BACKENDS
    vocabulary: str | None = MISSING  # ORBvoc.txt; null: build one
    vocab_cache: str = MISSING  # folder of the built vocabularies
    vocab: VocabularySchema = field(default_factory=VocabularySchema)  # type: ignore[valid-type]
    orb: OrbOverrides = field(default_factory=OrbOverrides)
    timeout_s: float | None = MISSING  # per ORB-SLAM3 run


SCHEMA_GROUP = "schema"  # ConfigStore group of the schemas (not an option a command line picks)


def register_schemas() -> None:
    """schema/regime, schema/hardware, schema/slam and schema/dataset/<name> in Hydra's ConfigStore."""
    store = ConfigStore.instance()
    store.store(group=SCHEMA_GROUP, name="regime", node=RegimeConfig)
    store.store(group=SCHEMA_GROUP, name="hardware", node=HardwareConfig)
    store.store(group=SCHEMA_GROUP, name="slam", node=SlamConfig)
    for name, schema in DATASET_SCHEMAS.items():
        store.store(group=f"{SCHEMA_GROUP}/dataset", name=name, node=schema)


register_schemas()

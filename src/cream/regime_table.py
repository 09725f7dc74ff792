"""The regime table: what each training regime of the paper is, in one place.

Config validation, the LightningModules' stages, report ordering and labels, resume, export and evaluation
all read this table; adding a regime means one row here and one module in `cream.regimes`.
Pure data (no torch), so the config checks can import it cheaply.
"""

from __future__ import annotations

from dataclasses import dataclass

from cream.registry import Registry

VIDEO_STAGES = ("video", "video_kd")  # the stages of view synthesis (regime.video.*)


@dataclass(frozen=True, kw_only=True)
class RegimeSpec:
    name: str  # the `regime=` option and conf/regime/<name>.yaml
    label: str  # its Table II row label
    network: str  # the config node it trains: "teacher" or "model" (the student)
    # in order: "tensor" (Eq. 2, regime.tensor_epochs), "depth" (regime.epochs), "distil" (output
    # distillation: the teacher's depth on every frame plus the depth loss on labelled ones, regime.epochs),
    # "video" (monodepth2's photometric loss on ordered frames, plus the depth loss on labelled ones,
    # regime.epochs), "video_kd" (video's loss plus the teacher's depth on the same frames, regime.epochs)
    stages: tuple[str, ...]
    transplant: bool = False  # the teacher's solver is copied in and frozen when the depth stage starts
    all_labels: bool = False  # the depth stage reads every training frame with its label (the upper bound)
    poses: str | None = None  # the video stage's poses when the regime fixes them (video_given: "given")

    @property
    def tensor_stage(self) -> bool:
        return "tensor" in self.stages

    @property
    def needs_teacher(self) -> bool:
        """Reads a trained teacher file (the tensor or distillation target, or the transplanted solver)."""
        return self.tensor_stage or self.transplant or self.reads_teacher_depth

    @property
    def reads_teacher_depth(self) -> bool:
        """Regresses the teacher's depth (kd's distillation, video_kd): teacher.cache holds its depth."""
        return "distil" in self.stages or "video_kd" in self.stages

    @property
    def self_supervised(self) -> bool:
        """Trains on ordered frames by view synthesis (cream.video); also scored median-scaled."""
        return any(s in VIDEO_STAGES for s in self.stages)

    @property
    def reads_teacher_tensor(self) -> bool:
        """Matches the teacher's penultimate tensor or reads it through a transplanted solver: a student
        narrower than 64 channels needs its adapter (model.adapter=auto)."""
        return self.tensor_stage or self.transplant

    def frames(self, stage: str) -> str:
        """Which training frames a stage reads: "all" (labelled and unlabelled), "labelled", or "windows" (the
        video stages: the targets, labelled or not, whose window of source frames is whole)."""
        if stage in VIDEO_STAGES:
            return "windows"
        return "all" if stage in ("tensor", "distil") or self.all_labels else "labelled"

    @property
    def needs_labels(self) -> bool:
        """Some stage trains on the labelled frames alone (dataset.labelled_fraction=0 leaves it nothing)."""
        return any(self.frames(st) == "labelled" for st in self.stages)

    @property
    def is_teacher(self) -> bool:
        return self.network == "teacher"

    @property
    def exportable(self) -> bool:
        """A real-time student: the export callback and export.py emit its ONNX."""
        return self.network == "model"


@dataclass(frozen=True)
class EpochFrames:
    """Which training frames ("labelled" or "all") each epoch of a regime reads: a pure function of the
    regime and its epochs, so the DataModule gets it when built (picklable: DDP spawn pickles it)."""

    regime: str
    epochs: int
    tensor_epochs: int = 0

    def stages(self) -> list[tuple[str, int]]:
        """(stage name, epochs) in order, from the regime table."""
        epochs = {"tensor": self.tensor_epochs, "depth": self.epochs, "distil": self.epochs}
        epochs |= {s: self.epochs for s in VIDEO_STAGES}
        return [(s, epochs[s]) for s in REGIMES[self.regime].stages]

    def stage_index(self, epoch: int) -> int:
        end = 0
        for i, (_, n) in enumerate(self.stages()):
            end += n
            if epoch < end:
                return i
        return len(self.stages()) - 1

    def __call__(self, epoch: int) -> str:
        stages = self.stages()
        return REGIMES[self.regime].frames(stages[self.stage_index(epoch)][0])


BASELINE = "r"  # the student trained alone: every transfer regime is compared with it

# In the paper's Table II row order.
REGIMES: Registry[RegimeSpec] = Registry(
    "regime",
    {
        s.name: s
        for s in (
            RegimeSpec(name="teacher", label="Teacher (baseline)", network="teacher", stages=("depth",)),
            # a pretrained teacher (teacher=hf|module): only its CReaM head trains, on the frozen network
            RegimeSpec(
                name="teacher_head",
                label="Teacher (pretrained, fitted head)",
                network="teacher",
                stages=("depth",),
            ),
            RegimeSpec(name="r", label="R", network="model", stages=("depth",)),
            RegimeSpec(name="t", label="T", network="model", stages=("tensor", "depth")),
            RegimeSpec(
                name="t_tr", label="T+TR", network="model", stages=("tensor", "depth"), transplant=True
            ),
            RegimeSpec(name="tr", label="TR", network="model", stages=("depth",), transplant=True),
            # output distillation (Hinton et al. 2015; Hu et al. 2021 for depth): a reviewer's baseline
            RegimeSpec(name="kd", label="KD", network="model", stages=("distil",)),
            # R with every frame labelled, dataset.labelled_fraction ignored: a few-labels upper bound
            RegimeSpec(
                name="r_all",
                label="R (all frames labelled)",
                network="model",
                stages=("depth",),
                all_labels=True,
            ),
            # self-supervision from video (monodepth2), the depth loss on labelled frames beside it
            RegimeSpec(name="video", label="Video", network="model", stages=("video",)),
            # video with the dataset's camera poses in place of the pose network: the geometry's upper bound
            RegimeSpec(
                name="video_given",
                label="Video (given poses)",
                network="model",
                stages=("video",),
                poses="given",
            ),
            # video's loss plus the teacher's depth on the same frames (NimbleD's recipe)
            RegimeSpec(name="video_kd", label="Video+KD", network="model", stages=("video_kd",)),
            # T's tensor stage on every frame, then video_kd's (the teacher's tensors, then its depth)
            RegimeSpec(
                name="t_video_kd", label="T, then Video+KD", network="model", stages=("tensor", "video_kd")
            ),
        )
    },
)


def regime_spec(name: str) -> RegimeSpec:
    return REGIMES.lookup(name)


def label(name: str) -> str:
    """The Table II label of a regime; an unknown name (an older run) is shown as it is."""
    return REGIMES[name].label if name in REGIMES else name


def row_rank(name: str) -> int:
    """Position in the paper's row order; unknown names last."""
    return list(REGIMES).index(name) if name in REGIMES else len(REGIMES)


def is_teacher(name: str) -> bool:
    return name in REGIMES and REGIMES[name].is_teacher


def all_labels(name: str) -> bool:
    """R with every frame labelled (r_all): the baseline's upper bound, one line with R in the curve."""
    return name in REGIMES and REGIMES[name].all_labels

"""The search state of prune.py: one checkpoint's data, fine-tuning, losses and timing, the latency table and
each step's proposals."""

from __future__ import annotations

import contextlib
import copy
import itertools
import logging
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
from torch import nn
from torch.utils.data import DataLoader, IterableDataset, Subset

from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.device import training_precision
from cream.errors import CreamError
from cream.evaluation import score
from cream.export.onnx_export import resolution_label
from cream.losses import build_depth_loss
from cream.metrics import DepthMetrics
from cream.models.pruning import Prunable
from cream.models.student import Student
from cream.netadapt.block_timing import measure_in_network
from cream.netadapt.latency_table import LatencyTable, TableError, read_table, write_table
from cream.regimes import REGIME_MODULES
from cream.runtime.checkpoint import TrainedRun
from cream.runtime.predictor import DepthPredictor
from cream.runtime.teachers import load_any_teacher
from cream.runtime.timing import fps_stats, machine, time_backend
from cream.settings.nodes import frozen
from cream.settings.prune_keys import PruneSettings

log = logging.getLogger(__name__)
SCORED = ("delta1", "abs_rel", "rmse")


class NextBatches(IterableDataset):
    """The next `n` batches of a stream that is never reset, drawn as the fit asks for them."""

    def __init__(self, stream: Iterator[dict], n: int) -> None:
        self.stream, self.n = stream, n

    def __iter__(self) -> Iterator[dict]:
        return itertools.islice(self.stream, self.n)


@contextlib.contextmanager
def quiet_lightning() -> Iterator[None]:
    """Each fine-tune is a short Lightning fit: without its start-up lines and its data-loader advice."""
    logger = logging.getLogger("lightning.pytorch")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


class Search:
    """One checkpoint's data, losses and timing, shared by every step of the search."""

    def __init__(self, settings: PruneSettings, run: TrainedRun, out: Path) -> None:
        self.settings, self.run, self.out = settings, run, out
        self.h, self.w = settings.resolution
        p = settings.search
        self.dataset = dict(run.config["dataset"])
        self.dm = build_datamodule(frozen(self.dataset))
        self.dm.seed = p.seed
        self.dm.prepare_data()
        self.dm.setup()
        self.batches = itertools.cycle(self.dm.train_dataloader())  # the fine-tune stream, never reset
        val = self.dm.datasets["val"]
        n = len(val) if p.val_images is None else min(len(val), p.val_images)
        self.quick_val = DataLoader(
            Subset(val, range(n)), batch_size=int(self.dataset["eval_batch_size"]), collate_fn=collate
        )
        loss = dict(run.config.get("loss") or {"name": "l1"})
        self.depth_loss = build_depth_loss(loss.pop("name"), **loss)
        self.teacher = None
        if p.loss == "tensor":
            self.teacher, _ = load_any_teacher(
                "auto", run, "prune.loss=tensor", "prune with prune.loss=depth (the default)"
            )
            self.teacher.eval()
        self.calib: dict = {}  # int8 calibration batches, shared by every network timed
        self.precision, why = training_precision(p.precision, "cpu")
        log.info("fine-tunes in %s (%s)", self.precision, why)

    # ----- accuracy ---------------------------------------------------------------------------------
    def scores(self, net: nn.Module, loader: DataLoader | None = None, split: str = "val") -> dict:
        loader = loader or getattr(self.dm, f"{split}_dataloader")()
        result = score(net.eval(), loader, DepthMetrics(**self.dm.metric_kwargs))
        return {k: result["metrics"][k] for k in SCORED}

    def finetune(self, net: Prunable, steps: int) -> Prunable:
        """`steps` Adam steps (prune.lr, constant) of train.py's DepthModule and Lightning loop, in
        prune.precision: regime r's depth stage, or with prune.loss=tensor regime t's tensor stage against the
        checkpoint's teacher. The batches are the next `steps` of one training stream that is never reset."""
        if steps <= 0:
            return net
        lr = self.settings.search.lr
        module = REGIME_MODULES["r" if self.teacher is None else "t"](
            net=net, depth_loss=self.depth_loss, metric_kwargs=self.dm.metric_kwargs,
            epochs=1, tensor_epochs=1,
            optim={"lr": lr, "weight_decay": 0.0, "lr_step_epochs": 1, "lr_gamma": 1.0}, teacher=self.teacher,
            channels_last=bool(self.run.config.get("channels_last", False)),
        )  # fmt: skip
        trainer = L.Trainer(
            max_steps=steps, max_epochs=1, accelerator="cpu", devices=1, precision=self.precision,
            logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
            num_sanity_val_steps=0, limit_val_batches=0,
        )  # fmt: skip
        batches = DataLoader(NextBatches(self.batches, steps), batch_size=None)
        with quiet_lightning():
            try:
                trainer.fit(module, train_dataloaders=batches)
            except CreamError as err:
                if "non-finite" not in str(err):
                    raise
                raise CreamError(
                    f"{str(err).split(';')[0]} in a fine-tune: lower prune.lr (now {lr})"
                ) from None
        return net.eval()

    # ----- latency ----------------------------------------------------------------------------------
    def timer(self, net: Prunable) -> Callable[[], float]:
        """The whole network built on the backend once; each call times it at batch 1 as bench.py does
        (warmup, then runs frames) and returns the mean ms per frame."""
        d, s = self.dataset, self.settings
        with tempfile.TemporaryDirectory(prefix="cream_prune_") as tmp:  # ONNX read at build time only
            predictor = DepthPredictor(
                net=copy.deepcopy(net).eval(), min_depth=float(d["min_depth"]),
                max_depth=float(d["max_depth"]), label="pruning candidate", backend=s.backend,
                work_dir=Path(tmp), dataset=d, calib_images=s.calib_images, threads=s.threads,
                calib_cache=self.calib,
            )  # fmt: skip
            be = predictor.backend_for(self.h, self.w)
        if be.run is None:
            raise CreamError(f"backend={s.backend}: {be.note.removeprefix('skipped: ')}")
        x = np.random.default_rng(0).random((1, 3, self.h, self.w), dtype=np.float32)
        return lambda: fps_stats(time_backend(be, x, s.warmup, s.runs))["mean_ms"]

    def measure(self, net: Prunable) -> dict[str, Any]:
        """prune.repeats timings of the network: fps of their median, with the spread (min, max)."""
        time_once = self.timer(net)
        ms = sorted(time_once() for _ in range(self.settings.search.repeats))
        mid = float(np.median(ms))
        return {"mean": 1000.0 / mid, "min": 1000.0 / ms[-1], "max": 1000.0 / ms[0], "mean_ms": mid, "ms": ms}


def load_table(search: Search, net: Prunable, shapes: list[str]) -> LatencyTable:
    """latency_table=<file>, checked against the resolution; else every needed entry timed on the backend."""
    s = search.settings
    if s.latency_table is not None:
        try:
            table = read_table(s.latency_table)
        except TableError as err:
            raise CreamError(str(err)) from None
        if table.resolution != (search.h, search.w):
            th, tw = table.resolution
            raise CreamError(
                f"latency table {s.latency_table} is for {resolution_label(th, tw)}, not resolution="
                f"[{search.h},{search.w}]: pass resolution=[{th},{tw}] or time the blocks at this size"
            )
        return table
    table = measure_in_network(
        net, shapes, s.search.granularity,
        search.timer, s.search.repeats, (search.h, search.w), s.backend, _cpu_name(),
        s.search.table_points,
    )  # fmt: skip
    write_table(str(search.out / "latency_table.csv"), table)
    return table


def _cpu_name() -> str:
    m = machine()
    return f"{m['cpu']} ({m['cores']} cores)"


def proposals(net: Prunable, shapes: list[str], table: LatencyTable, want_ms: float, g: int) -> list[dict]:
    """Per block: the widest width (a multiple of g) that saves want_ms by the table. Where no block can
    save that much, the request halves (to a sixty-fourth), then every block offers one step of g."""
    options = {  # a Jetson table times the blocks only: there Table I's trunks stay as they are
        i: [w for w in range(mid - 1, 0, -1) if w % g == 0]
        for i, mid in enumerate(net.widths)
        if not (isinstance(net, Student) and i >= Student.INNER and shapes[i] not in table.blocks)
    }

    def offer(i: int, w: int, meets: bool) -> dict:
        now = table.ms(shapes[i], net.widths[i])
        saved = now - table.ms(shapes[i], w)
        return {
            "block": i,
            "shape": shapes[i],
            "from": net.widths[i],
            "to": w,
            "saved_ms": saved,
            "meets": meets,
        }

    for halving in range(7):
        want = want_ms / 2**halving
        found = []
        for i, widths in options.items():
            now = table.ms(shapes[i], net.widths[i])
            w = next((w for w in widths if now - table.ms(shapes[i], w) >= want), None)
            if w is not None:
                found.append(offer(i, w, True) | {"asked_ms": want})
        if found:
            return found
    return [p for p in (offer(i, ws[0], False) for i, ws in options.items() if ws) if p["saved_ms"] > 0]

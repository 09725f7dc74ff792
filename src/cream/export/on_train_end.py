"""Lightning callback: at the end of training, export the student's best checkpoint into the run folder."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L

from cream.export.onnx_export import ExportInfo
from cream.regimes.table import is_teacher

log = logging.getLogger(__name__)


class ExportOnTrainEnd(L.Callback):
    """Export the trained student (never a teacher run) for one hardware profile, cheaply.

    Args:
        hardware: a profile: train.py's `hardware` node, or a name in conf/hardware/ (tx2, xavier_nx, ...).
        resolutions: [[H, W], ...] to export; None = the profile's resolutions.
        parity_tol: ONNX Runtime vs PyTorch tolerance in metres; None skips the parity run.
        bundle: also write the profile's trtexec timing bundle (run.sh + parser) beside the ONNX files.
    """

    def __init__(
        self,
        hardware: Any = "tx2",
        resolutions: list[list[int]] | None = None,
        parity_tol: float | None = 1e-4,
        bundle: bool = True,
    ) -> None:
        from cream.export.profiles import check_profile, check_resolutions, load_profile

        self.profile = load_profile(hardware)  # a bad profile fails before training, not after
        check_profile(self.profile)
        if resolutions is not None:
            check_resolutions(resolutions)
        self.resolutions, self.parity_tol, self.bundle = resolutions, parity_tol, bundle
        self.result: dict | None = None

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        from cream.export.pipeline import export_all, resolve_student

        regime = pl_module.hparams.get("regime", "?") if hasattr(pl_module, "hparams") else "?"
        if not trainer.is_global_zero or is_teacher(regime) or trainer.sanity_checking:
            return
        started = time.time()
        best = getattr(trainer.checkpoint_callback, "best_model_path", "") or None
        if best:
            net, info, dataset = resolve_student(best, "")
        else:  # no checkpoint callback: the weights in memory
            data = (pl_module.hparams.get("config") or {}).get("dataset", {})
            net = pl_module.net
            info = ExportInfo(
                regime=regime,
                dataset=data.get("name"),
                min_depth=data.get("min_depth"),
                max_depth=data.get("max_depth"),
            )
        out = Path(trainer.default_root_dir) / "export" / self.profile.name
        self.result = export_all(
            net,
            self.profile,
            out,
            info,
            resolutions=self.resolutions,
            parity_tol=self.parity_tol,
            bundle=self.bundle,
        )
        log.info("exported the student for %s to %s in %.1f s", self.profile.name, out, time.time() - started)

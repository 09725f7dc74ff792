"""W&B lineage: teacher files and students' checkpoints as artifacts, so W&B draws teacher -> students.

A teacher run logs its published file as a `teacher` artifact; every student logs its best checkpoint and
exported ONNX files as a `model` artifact of its own run and declares the teacher artifact it used. W&B
refuses `use_artifact` in an offline run, so offline (the default) the student records the name in its run
config (`teacher_artifact`) and in metrics.json; after `wandb sync`, `python -m cream.lineage <multirun or
run folders>` declares each student's teacher online, and the lineage graph shows teacher -> students.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import Any

from cream.errors import CreamError, exit_on_error
from cream.io import read_regular
from cream.regime_table import is_teacher
from cream.reporting.rows import read_result
from cream.reporting.wandb_online import INIT_TIMEOUT_S, has_key

log = logging.getLogger(__name__)


def artifact_name(kind: str, *parts: Any) -> str:
    """W&B artifact names allow letters, digits, '-', '_' and '.'."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", "-".join([kind, *map(str, parts)]))


def teacher_artifact_name(teacher_file: str | Path) -> str:
    """One name per teacher file: its dataset/experiment/sweep folders and file name (keyed like the file)."""
    path = Path(teacher_file)
    return artifact_name("teacher", *path.parts[-4:-1], path.stem)


def _artifact(name: str, kind: str, files: list[Path], metadata: dict[str, Any]):
    import wandb

    art = wandb.Artifact(name, type=kind, metadata=metadata)
    for f in files:
        art.add_file(str(f), name=f.name if f.suffix != ".onnx" else f"onnx/{f.name}")
    return art


def log_lineage(
    loggers: list, result: dict[str, Any], teacher_file: str | None, out: Path, run_name: str
) -> list[str]:
    """Log the run's artifacts to its W&B run (if it has one); returns the artifact names logged or used."""
    from lightning.pytorch.loggers import WandbLogger

    runs = [lg.experiment for lg in loggers if isinstance(lg, WandbLogger)]
    if not runs:
        return []
    run, names = runs[0], []
    meta = {k: result.get(k) for k in ("regime", "dataset", "seed", "experiment", "test")}
    if result.get("published_teacher"):
        name = teacher_artifact_name(result["published_teacher"])
        run.log_artifact(_artifact(name, "teacher", [Path(result["published_teacher"])], meta))
        names.append(name)
    elif teacher_file:
        name = teacher_artifact_name(teacher_file)
        run.config.update({"teacher_artifact": name}, allow_val_change=True)
        if not run.offline:  # offline runs cannot declare inputs: `python -m cream.lineage` after the sync
            run.use_artifact(f"{name}:latest")
        names.append(name)
    if not is_teacher(result.get("regime", "")) and result.get("best_checkpoint"):
        files = [Path(result["best_checkpoint"]), *sorted((out / "export").glob("*/*.onnx"))]
        name = artifact_name("student", run_name)
        run.log_artifact(_artifact(name, "model", files, meta))
        names.append(name)
    log.info("W&B artifacts: %s", ", ".join(names))
    return names


def link(folders: list[str], init_timeout: float = INIT_TIMEOUT_S) -> list[tuple[str, str]]:
    """Online, after `wandb sync`: declare each student run's teacher artifact (from its metrics.json).

    Returns (W&B run id, teacher artifact) per run linked.
    """
    import wandb

    if not has_key():  # linking is online by nature: no offline fallback, one line before any work
        raise CreamError(
            "python -m cream.lineage declares artifacts on the W&B server and needs a key: run `wandb login` "
            "or set WANDB_API_KEY"
        )
    settings = wandb.Settings(init_timeout=init_timeout)
    linked = []
    for folder in folders:
        for path in sorted(Path(folder).glob("**/metrics.json")):
            result = read_result(path)  # the one validating reader: bad JSON, NaN or a wrong type is one line
            teacher = (result.get("teacher") or {}).get("path")
            record = path.parent / "run.json"
            run_id = _wandb_id_of(record) if record.is_file() else None
            if not teacher or not run_id:
                continue
            project = result.get("wandb_project") or "cream"
            try:
                run = wandb.init(id=run_id, resume="must", project=project, settings=settings)
            except wandb.errors.CommError as err:
                raise CreamError(
                    f"W&B server not reached within {init_timeout:g} s ({str(err).splitlines()[0]}): "
                    f"run python -m cream.lineage again when it is reachable ({len(linked)} runs linked)"
                ) from None
            run.use_artifact(f"{teacher_artifact_name(teacher)}:latest")
            run.finish()
            linked.append((run_id, teacher_artifact_name(teacher)))
    return linked


def _wandb_id_of(record: Path) -> str | None:
    """The W&B run id a run.json records (None: none recorded); a file that is no record is one line."""
    try:
        run_id = json.loads(read_regular(record)).get("wandb_id")
    except (ValueError, AttributeError, RecursionError):
        raise CreamError(
            f"{record} is not a run record (JSON object); rerun that job or leave it out"
        ) from None
    return run_id if isinstance(run_id, str) else None


def wandb_id(loggers: list) -> str | None:
    from lightning.pytorch.loggers import WandbLogger

    ids = [lg.experiment.id for lg in loggers if isinstance(lg, WandbLogger)]
    return ids[0] if ids else None


def finish_wandb(loggers: list) -> None:
    from lightning.pytorch.loggers import WandbLogger

    if any(isinstance(lg, WandbLogger) for lg in loggers):
        import wandb

        wandb.finish()  # a multirun starts a fresh W&B run per job


if __name__ == "__main__":
    import sys

    for run_id, name in exit_on_error(link)(sys.argv[1:]):
        print(f"{run_id} uses {name}")

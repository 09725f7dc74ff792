"""The regimes' mechanics: transplant, stages, frozen solver, the teacher kept out of checkpoints."""

from __future__ import annotations

import lightning as L
import pytest
import torch

from cream.data import build_datamodule
from cream.errors import CreamError
from cream.models import Student, Teacher
from cream.regime_table import BASELINE
from cream.regimes import REGIME_MODULES, REGIMES, regime_spec
from cream.regimes.factory import build_module
from cream.reporting.rows import Run
from cream.settings.composed import validate
from cream.settings.training import train_settings
from cream.tasks.report import order_and_label
from cream.transfer.transplant import transplant_solver
from helpers.trainer import quiet_trainer


def small_teacher() -> Teacher:
    torch.manual_seed(1)
    return Teacher(layers=(1, 1, 1, 1), width=8).eval()


class Snapshot(L.Callback):
    """Copies the student's weights at the end of every epoch."""

    def __init__(self) -> None:
        self.states: list[dict[str, torch.Tensor]] = []

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        self.states.append({k: v.detach().clone() for k, v in pl_module.net.state_dict().items()})


def fit(cfg, teacher=None):
    dm = build_datamodule(cfg.dataset)
    module = build_module(train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=teacher)
    before = {k: v.detach().clone() for k, v in module.net.state_dict().items()}
    snap = Snapshot()
    trainer = quiet_trainer(max_epochs=module.total_epochs, callbacks=[snap], num_sanity_val_steps=0)
    trainer.fit(module, datamodule=dm)
    return module, before, snap.states


def changed(a: dict, b: dict, prefix: str) -> bool:
    return any(not torch.equal(a[k], b[k]) for k in a if k.startswith(prefix) and a[k].is_floating_point())


def test_transplant_function_copies_and_freezes():
    teacher, student = small_teacher(), Student()
    assert not torch.equal(teacher.solver.weight, student.solver.weight)
    copied = transplant_solver(teacher, student)
    assert copied == {"weight": [1, 64, 3, 3], "bias": [1]}
    assert torch.equal(student.solver.weight, teacher.solver.weight)
    assert torch.equal(student.solver.bias, teacher.solver.bias)
    assert not any(p.requires_grad for p in student.solver.parameters())


def test_transplant_rejects_a_solver_of_another_shape():
    teacher, student = small_teacher(), Student()
    teacher.solver = torch.nn.Conv2d(32, 1, 3, padding=1)
    with pytest.raises(CreamError, match=r"shape \(1, 32, 3, 3\) but the student's is \(1, 64, 3, 3\)"):
        transplant_solver(teacher, student)


@pytest.mark.slow
def test_tr_solver_is_the_teacher_s_and_unchanged_by_training(make_cfg):
    teacher = small_teacher()
    module, before, states = fit(make_cfg(["debug=fast", "regime=tr", "regime.epochs=2"]), teacher)
    after = module.net.state_dict()
    assert torch.equal(after["solver.weight"], teacher.solver.weight)
    assert torch.equal(after["solver.bias"], teacher.solver.bias)
    assert torch.equal(states[0]["solver.weight"], states[1]["solver.weight"])
    assert changed(before, after, "encoder.") and changed(before, after, "decoder.")


@pytest.mark.slow
def test_t_trains_features_first_then_everything(make_cfg):
    teacher = small_teacher()
    cfg = make_cfg(["debug=fast", "regime=t", "regime.tensor_epochs=1", "regime.epochs=1"])
    module, before, (after_tensor, after_depth) = fit(cfg, teacher)
    assert module.stages() == [("tensor", 1), ("depth", 1)]
    assert torch.equal(before["solver.weight"], after_tensor["solver.weight"])  # no gradient in stage 1
    assert changed(before, after_tensor, "encoder.")
    assert not torch.equal(after_tensor["solver.weight"], after_depth["solver.weight"])  # freed in stage 2


@pytest.mark.slow
def test_t_tr_transplants_at_the_start_of_the_depth_stage(make_cfg):
    teacher = small_teacher()
    cfg = make_cfg(["debug=fast", "regime=t_tr", "regime.tensor_epochs=1", "regime.epochs=2"])
    module, before, (after_tensor, mid, end) = fit(cfg, teacher)
    assert torch.equal(before["solver.weight"], after_tensor["solver.weight"])
    assert torch.equal(mid["solver.weight"], teacher.solver.weight)
    assert torch.equal(end["solver.weight"], teacher.solver.weight)
    assert changed(mid, end, "encoder.")


def test_teacher_is_never_part_of_the_student(make_cfg):
    teacher = small_teacher()
    dm = build_datamodule(make_cfg(["debug=fast"]).dataset)
    module = build_module(
        train_settings(make_cfg(["debug=fast", "regime=tr"])), metric_kwargs=dm.metric_kwargs, teacher=teacher
    )
    assert all(k.startswith("net.") for k in module.state_dict())
    assert all(not n.startswith("teacher") for n, _ in module.named_modules())
    assert not any(p.requires_grad for p in teacher.parameters()) and not teacher.training


def test_non_finite_loss_stops_with_step_and_batch(make_cfg):
    cfg = make_cfg(["debug=fast"])
    dm = build_datamodule(cfg.dataset)
    module = build_module(train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=None)

    class NaNLoss(torch.nn.Module):
        def forward(self, pred, gt, valid):
            return (pred * float("nan")).mean()

    module.depth_loss = NaNLoss()
    trainer = quiet_trainer(max_epochs=1)
    with pytest.raises(
        CreamError, match=r"non-finite depth loss \(nan\) at epoch 0, step 0, batch 0 \(samples \["
    ):
        trainer.fit(module, datamodule=dm)


def _stage2_first_lr(cfg, teacher, tmp_path, ckpt_after_stage1: bool = False) -> tuple[float, list[float]]:
    """Train cfg and return the learning rate logged at the first step of stage 2 and every logged lr;
    with ckpt_after_stage1, stop after stage 1, save, and resume into stage 2 from that checkpoint."""
    import csv

    from lightning.pytorch.loggers import CSVLogger

    dm = build_datamodule(cfg.dataset)
    module = build_module(train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=teacher)
    n1 = module.stages()[0][1]
    logger = CSVLogger(tmp_path, name="lr")
    trainer = quiet_trainer(max_epochs=module.total_epochs, logger=logger, log_every_n_steps=1)
    ckpt = None
    if ckpt_after_stage1:
        first = quiet_trainer(max_epochs=n1, num_sanity_val_steps=0)
        first.fit(module, datamodule=dm)
        ckpt = tmp_path / "stage1.ckpt"
        first.save_checkpoint(ckpt)
        module = build_module(
            train_settings(cfg), metric_kwargs=dm.metric_kwargs, teacher=teacher
        )  # a fresh process would rebuild it
    trainer.fit(module, datamodule=dm, ckpt_path=ckpt)
    rows = list(csv.DictReader(open(logger.log_dir + "/metrics.csv")))
    lrs = [(int(r["epoch"]), float(r["train/lr"])) for r in rows if r.get("train/lr")]
    return next(lr for epoch, lr in lrs if epoch == n1), [lr for _, lr in lrs]


@pytest.mark.parametrize("regime", ["t", "t_tr"])
@pytest.mark.slow
def test_each_stage_starts_a_fresh_optimiser(regime, make_cfg, tmp_path):
    # lr halves every epoch: one optimiser across both stages would enter stage 2 at 1e-3 / 4
    base = ["debug=fast", f"regime={regime}", "regime.tensor_epochs=2", "regime.epochs=1"]
    base += ["optim.lr=1e-3", "optim.lr_step_epochs=1"]
    lr, lrs = _stage2_first_lr(make_cfg(base), small_teacher(), tmp_path)
    assert lr == pytest.approx(1e-3)  # the recipe's own start, not 2.5e-4
    assert lrs[0] == pytest.approx(1e-3) and min(lrs) == pytest.approx(5e-4)
    lr, _ = _stage2_first_lr(make_cfg([*base, "regime.stage2.lr=3e-4"]), small_teacher(), tmp_path / "b")
    assert lr == pytest.approx(3e-4)


@pytest.mark.slow
def test_resume_across_the_stage_boundary_starts_stage_2_fresh(make_cfg, tmp_path):
    cfg = make_cfg(["debug=fast", "regime=t_tr", "regime.tensor_epochs=2", "regime.epochs=1"])
    cfg.optim.lr_step_epochs = 1
    lr, lrs = _stage2_first_lr(cfg, small_teacher(), tmp_path, ckpt_after_stage1=True)
    assert lr == pytest.approx(cfg.optim.lr) and len(lrs) > 0


def test_a_busy_cpu_is_detected_before_training():
    import subprocess
    import sys

    from cream.device import busy_elsewhere

    child = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        assert busy_elsewhere(0.5) > 0.5  # the child keeps about one core busy
    finally:
        child.kill()
        child.wait()


# ----- the regime table: every row is a module with its stages, transplant and network -----------------
@pytest.mark.parametrize("spec", list(REGIMES.values()), ids=list(REGIMES))
def test_each_table_row_builds_its_module_with_its_stages(spec, make_cfg):
    epochs = ["regime.tensor_epochs=2"] if spec.tensor_stage else []
    cfg = make_cfg(["debug=fast", f"regime={spec.name}", "regime.epochs=3", *epochs])
    dm = build_datamodule(cfg.dataset)
    module = build_module(
        train_settings(cfg),
        metric_kwargs=dm.metric_kwargs,
        teacher=small_teacher() if spec.needs_teacher else None,
    )
    assert type(module) is REGIME_MODULES[spec.name] and module.spec is spec
    assert module.stages() == [(s, 2 if s == "tensor" else 3) for s in spec.stages]
    assert type(module.net) is (Teacher if spec.is_teacher else Student)
    before = module.net.solver.weight.detach().clone()
    module.enter_stage("depth")
    if spec.transplant:  # the teacher's solver, frozen
        assert torch.equal(module.net.solver.weight, module.teacher.solver.weight)
        assert not module.net.solver.weight.requires_grad
    else:
        assert torch.equal(module.net.solver.weight, before) and module.net.solver.weight.requires_grad


@pytest.mark.parametrize("spec", list(REGIMES.values()), ids=list(REGIMES))
def test_the_config_check_follows_the_table(spec, make_cfg):
    wrong_tensor = "regime.tensor_epochs=0" if spec.tensor_stage else "regime.tensor_epochs=1"
    with pytest.raises(CreamError, match="tensor"):
        validate(make_cfg(["debug=fast", f"regime={spec.name}", wrong_tensor]))
    if len(spec.stages) < 2:
        with pytest.raises(CreamError, match="has one stage"):
            validate(make_cfg(["debug=fast", f"regime={spec.name}", "+regime.stage2.lr=0.1"]))


def test_report_rows_follow_the_table_order_and_labels(tmp_path):
    runs = [
        Run(name="", regime=name, metrics={}, protocol={}, path=tmp_path / name)
        for name in reversed(list(REGIMES))
    ]
    ordered = order_and_label(runs)
    assert [r.regime for r in ordered] == list(REGIMES)
    assert [r.name for r in ordered] == [s.label for s in REGIMES.values()]
    students = [s.name for s in REGIMES.values() if not s.is_teacher]
    assert regime_spec("t_tr").label == "T+TR" and list(REGIMES)[0] == "teacher" and students[0] == BASELINE
    with pytest.raises(
        CreamError,
        match=r"unknown regime 'trr' \(valid: kd, r, r_all, t, t_tr, t_video_kd, teacher, teacher_head, tr, "
        r"video, video_given, video_kd\)",
    ):
        regime_spec("trr")

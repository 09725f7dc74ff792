"""Any depth network as the teacher (issue 15): transformers folders and any module under a fitted head.

Tiny randomly initialised Depth Anything (DINOv2 backbone, patch 14) and GLPN (hierarchical, stride 32) models
are saved with save_pretrained into a temporary folder: no weights are downloaded, nothing leaves the machine.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from cream.data import build_datamodule
from cream.data.datamodule import collate
from cream.errors import CreamError
from cream.models import build_network
from cream.models.pretrained import HF_EXTRA, PretrainedTeacher, hf_teacher, module_teacher
from cream.runtime.checkpoint import build_from_files
from cream.runtime.teachers import load_teacher, save_teacher
from cream.transfer.teacher_cache import build_cache, check_cacheable
from helpers.config import compose_cfg
from helpers.hf_tiny import save_tiny
from helpers.trainer import fit

transformers = pytest.importorskip("transformers")

TINY_NET = '''
import torch
from torch import nn


class TinyDepth(nn.Module):
    """A user's own depth network: any module, any call signature of one tensor."""

    def __init__(self, width: int = 8):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(3, width, 3, stride=2, padding=1), nn.ReLU(), nn.Conv2d(width, width, 3, padding=1)
        )
        self.out = nn.Conv2d(width, 1, 1)

    def forward(self, x):
        return self.out(self.body(x))
'''


@pytest.fixture(scope="module")
def hf(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("hf_models")
    saved = save_tiny(folder, ["depth_anything", "glpn"])
    return {"da": saved["depth_anything"].rename(folder / "da"), "glpn": saved["glpn"]}


@pytest.fixture
def tiny_module(tmp_path, monkeypatch) -> str:
    (tmp_path / "user_nets.py").write_text(TINY_NET)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("user_nets", None)
    return "user_nets.TinyDepth"


# ----- the teacher under its head ---------------------------------------------------------------------
@pytest.mark.parametrize(("name", "multiple", "size"), [("da", 14, (56, 70)), ("glpn", 32, (64, 64))])
def test_a_transformers_teacher_gives_the_64_channel_tensor_at_the_student_s_size(hf, name, multiple, size):
    teacher = build_network({"arch": "hf", "path": str(hf[name])})
    assert isinstance(teacher, PretrainedTeacher) and teacher.multiple == multiple
    assert teacher.source_size(48, 64) == size  # rounded up to its patch size / stride
    x = torch.rand(2, 3, 48, 64)
    feats = teacher.features(x)
    assert feats.shape == (2, 64, 48, 64) and teacher(x).shape == (2, 1, 48, 64)
    assert not any(k.startswith("source") for k in teacher.state_dict())  # never in a checkpoint
    assert all(not p.requires_grad for p in teacher.source.parameters())
    teacher.train()
    assert not teacher.source.training  # the source stays in eval mode
    teacher(x).mean().backward()  # only the head learns
    assert teacher.solver.weight.grad is not None and teacher.reduce[0].weight.grad is not None
    assert all(p.grad is None for p in teacher.source.parameters())
    assert teacher.record["source_sha256"] and teacher.record["model_type"] in ("depth_anything", "glpn")


def test_input_size_must_be_a_multiple_of_the_patch(hf):
    with pytest.raises(
        CreamError, match=r"the teacher takes \(multiples of 14.*teacher.input_size=\[56, 70\]"
    ):
        hf_teacher(str(hf["da"]), input_size=[48, 64])
    assert hf_teacher(str(hf["da"]), input_size=[56, 70]).source_size(48, 64) == (56, 70)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"path": "depth-anything/Depth-Anything-V2-Small-hf"}, "is not a local save_pretrained folder"),
        ({"features": "neck.nothing"}, "teacher.features 'neck.nothing' names no module of the teacher"),
        (
            {"features": "backbone"},
            "teacher.features 'backbone' gives a BackboneOutput, not a (B, C, H, W) tensor",
        ),
    ],
)
def test_bad_transformers_teachers_are_one_line(hf, kwargs, needle):
    with pytest.raises(CreamError) as err:
        hf_teacher(**{"path": str(hf["da"]), **kwargs})
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_folder_that_is_not_a_depth_model_is_one_line(tmp_path):
    transformers.BertConfig(hidden_size=8, num_hidden_layers=1, num_attention_heads=1).save_pretrained(
        tmp_path
    )
    with pytest.raises(CreamError, match="is not a transformers depth-estimation model"):
        hf_teacher(str(tmp_path))


def test_without_transformers_one_line_says_what_to_install(hf, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)
    with pytest.raises(CreamError, match=re.escape(f"teacher=hf needs transformers: {HF_EXTRA}")):
        hf_teacher(str(hf["da"]))


def test_any_module_is_a_teacher(tiny_module, tmp_path):
    from user_nets import TinyDepth

    weights = tmp_path / "tiny.pt"
    torch.save(TinyDepth().state_dict(), weights)
    teacher = build_from_files(
        {
            "arch": "module",
            "target": tiny_module,
            "features": "body.2",
            "weights": str(weights),
            "input_multiple": 2,
        }
    )
    assert teacher.features(torch.rand(1, 3, 48, 64)).shape == (1, 64, 48, 64)
    assert teacher.record["source"] == str(weights.resolve())
    with pytest.raises(CreamError, match="teacher.weights .* does not fit user_nets.TinyDepth"):
        build_from_files(
            {
                "arch": "module",
                "target": tiny_module,
                "features": "body.2",
                "kwargs": {"width": 4},
                "weights": str(weights),
            }
        )
    with pytest.raises(CreamError, match="cream.runtime reads weights files"):
        module_teacher(tiny_module, "body.2", weights=str(weights))
    with pytest.raises(CreamError, match="gives a tuple|names no module"):
        module_teacher(tiny_module, "body.9")


@pytest.mark.parametrize(
    ("target", "needle"),
    [
        ("os.system", r"names Python's standard library \(os\)"),  # refused before any import
        ("subprocess.Popen", r"names Python's standard library \(subprocess\)"),
        ("torch.nn.functional.relu", "is not a torch.nn.Module subclass"),
        ("no_such_pkg.Net", "no installed package 'no_such_pkg'"),
        ("os.__class__", "is not an import path"),
    ],
)
def test_teacher_target_builds_only_networks(target, needle):
    with pytest.raises(CreamError, match=needle):
        module_teacher(target, "body")


def test_a_crafted_head_file_cannot_name_a_function(tmp_path):
    path = save_teacher(
        tmp_path / "evil.pt",
        torch.nn.Conv2d(1, 1, 1),
        {"arch": "module", "target": "os.system", "features": "x"},
        {},
    )
    with pytest.raises(
        CreamError, match="holds a head on a pretrained module network, which cream builds only"
    ):
        load_teacher(path)  # a file never names what to import: nothing is imported from it
    with pytest.raises(CreamError, match=r"teacher.target=os.system names Python's standard library \(os\)"):
        load_teacher(path, arch={"arch": "module", "target": "os.system", "features": "x"})  # the config's


# ----- the cache ----------------------------------------------------------------------------------------
def test_the_cache_holds_the_teacher_s_tensors(hf, tmp_path, data_dir):
    cfg = compose_cfg(["debug=fast"], tmp_path, data_dir)
    dm = build_datamodule(cfg.dataset)
    dm.prepare_data()
    dm.setup("fit")
    teacher = hf_teacher(str(hf["glpn"]), precision="fp32").eval()
    data = dm.datasets["train"]
    cached = build_cache(teacher, data, tmp_path / "cache.npy", 5, collate)
    assert cached.shape == (len(data), 64, 48, 64) and cached.dtype == np.float16
    batch = collate([data[i] for i in (3, 0, 7)])
    with torch.no_grad():
        direct = teacher.features(batch["image"]).numpy()
    got = np.stack([cached[i] for i in batch["index"].tolist()]).astype(np.float32)
    assert np.allclose(got, direct, rtol=2e-3, atol=2e-3)  # float16 storage
    assert not list(tmp_path.glob(".cache.npy*"))  # written atomically


def test_the_cache_refuses_random_augmentation():
    check_cacheable({"name": "synthetic"})
    check_cacheable({"name": "nyu", "augment": {"enabled": False}})
    with pytest.raises(CreamError, match="dataset 'nyu' augments it at random: add dataset/augment=none"):
        check_cacheable({"name": "nyu", "augment": {"enabled": True}})


# ----- every regime ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_student_fits_the_missing_head_first_and_uses_the_cache(tiny_module, tmp_path, data_dir):
    teacher = [
        "teacher=module",
        f"teacher.target={tiny_module}",
        "teacher.features=body.2",
        "teacher.input_multiple=2",
        "teacher.head_epochs=1",
        "teacher.cache=true",
    ]
    result = fit(["regime=t_tr", *teacher], tmp_path, data_dir, "t_tr")
    assert (tmp_path / "t_tr" / "teacher_head" / "metrics.json").is_file()  # fitted before the student
    assert Path(result["teacher"]["path"]).is_file()
    assert len(list((tmp_path / "logs" / "teachers" / "cache").glob("synthetic-*.npy"))) == 1
    fit(["regime=t", *teacher], tmp_path, data_dir, "t")  # the same head and cache, read again
    assert len(list((tmp_path / "logs" / "teachers" / "cache").glob("synthetic-*.npy"))) == 1
    kd = fit(["regime=kd", "dataset.labelled_fraction=0.5", *teacher], tmp_path, data_dir, "kd")
    assert kd["frames"]["unlabelled"] > 0 and kd["teacher"]["path"] == result["teacher"]["path"]
    assert len(list((tmp_path / "logs" / "teachers" / "cache").glob("synthetic-*.npy"))) == 2  # + its depth


@pytest.mark.slow
def test_a_head_of_another_teacher_is_refused(hf, tmp_path, data_dir):
    head = fit(["regime=teacher_head", "teacher=hf", f"teacher.path={hf['da']}"], tmp_path, data_dir, "head")
    with pytest.raises(CreamError, match="was trained with source=.*da, but this student uses source=.*glpn"):
        fit(
            [
                "regime=tr",
                "teacher=hf",
                f"teacher.path={hf['glpn']}",
                f"teacher.checkpoint={head['published_teacher']}",
            ],
            tmp_path,
            data_dir,
            "tr",
        )


@pytest.mark.slow
def test_eval_scores_the_pretrained_teacher_and_its_students_diagnostics(hf, tmp_path, data_dir):
    from cream.tasks.evaluate import evaluate

    teacher = ["teacher=hf", f"teacher.path={hf['da']}"]
    fit(["regime=teacher_head", *teacher], tmp_path, data_dir, "head")
    fit(["regime=t", *teacher], tmp_path, data_dir, "t")
    for run, extra in (("head", ["median_scaling=true"]), ("t", ["diagnostics.teacher=auto"])):
        overrides = [f"ckpt={next((tmp_path / run / 'checkpoints').glob('best-*.ckpt'))}", *extra]
        cfg = compose_cfg(overrides, tmp_path, data_dir, name="eval")
        with open_dict(cfg):
            cfg.paths.output_dir = str(tmp_path / f"eval_{run}")
        result = evaluate(cfg, overrides=overrides)
        assert np.isfinite(result["abs_rel"])
    assert (
        json.loads((tmp_path / "eval_head" / "metrics.json").read_text())["protocol"]["median_scaling"]
        is True
    )
    assert "median scaling per image" in (tmp_path / "eval_head" / "metrics.md").read_text()
    assert (tmp_path / "eval_t" / "diagnostics.json").is_file()


def test_regime_and_teacher_must_agree(make_cfg, hf):
    from cream.settings.training import teacher_settings
    from cream.transfer.teacher_supply import check_teacher_choice

    with pytest.raises(CreamError, match="is pretrained: fit its head with regime=teacher_head"):
        check_teacher_choice(
            teacher_settings(make_cfg(["regime=teacher", "teacher=hf", f"teacher.path={hf['da']}"]))
        )
    with pytest.raises(CreamError, match="regime=teacher_head fits the head of a pretrained teacher"):
        check_teacher_choice(teacher_settings(make_cfg(["regime=teacher_head"])))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["teacher.path=/models/nope"], "teacher.path /models/nope is not a local save_pretrained folder"),
        ([], "teacher=hf needs teacher.path=<...>"),
    ],
)
def test_a_bad_teacher_folder_is_one_line_and_exit_2(args, needle, tmp_path, data_dir):
    from helpers.cli import run_cli

    proc = run_cli(["train.py", "regime=tr", "teacher=hf", "debug=fast", *args], tmp_path, data_dir)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines()[-1].startswith(f"error: {needle}")
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("damage", ["truncated", "zero bytes", "bad header", "corrupt", "wrong shapes"])
def test_broken_weights_in_a_transformers_folder_are_one_line(hf, tmp_path, damage):
    import json
    import shutil

    folder = Path(shutil.copytree(hf["glpn"], tmp_path / "glpn"))
    weights = folder / "model.safetensors"
    data = weights.read_bytes()
    if damage == "truncated":
        weights.write_bytes(data[: len(data) // 2])
    elif damage == "zero bytes":
        weights.write_bytes(b"")
    elif damage == "bad header":
        weights.write_bytes((10**9).to_bytes(8, "little") + data[8:])
    elif damage == "corrupt":
        weights.write_bytes(data[:8] + b"{not json at all" + data[24:])
    else:  # a config whose layers are wider than the saved weights
        spec = json.loads((folder / "config.json").read_text())
        spec["decoder_hidden_size"] = 24
        (folder / "config.json").write_text(json.dumps(spec))
    with pytest.raises(
        CreamError, match=r"is not a transformers depth-estimation model with safetensors"
    ) as err:
        hf_teacher(str(folder))
    assert "\n" not in str(err.value) and "save_pretrained" in str(err.value)


@pytest.mark.slow  # a transformers teacher computes a cache twice per case
@pytest.mark.parametrize("damage", ["truncated", "empty", "object array", "another teacher's", "no key file"])
def test_a_damaged_or_foreign_cache_is_named_and_rebuilt(hf, tmp_path, data_dir, damage, caplog):
    import logging
    import shutil

    from cream.transfer.teacher_cache import teacher_tensors

    cfg = compose_cfg(["debug=fast"], tmp_path, data_dir)
    dm = build_datamodule(cfg.dataset)
    dm.prepare_data()
    dm.setup("fit")
    teacher = hf_teacher(str(hf["glpn"]), precision="fp32").eval()
    data, dataset_cfg = dm.datasets["train"], dict(cfg.dataset)
    (tmp_path / "teacher.pt").write_bytes(b"this teacher")
    (tmp_path / "other.pt").write_bytes(b"another teacher")
    build = lambda teacher_file: teacher_tensors(  # noqa: E731
        teacher, tmp_path / teacher_file, dataset_cfg, data, tmp_path / "cache", 5, collate
    )
    good = build("teacher.pt")
    reference, path = np.array(good.array), good.path
    assert path.with_suffix(".json").is_file()
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:1000])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "object array":
        np.save(path, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    elif damage == "another teacher's":
        other = build("other.pt").path
        shutil.copy(other, path)
        shutil.copy(other.with_suffix(".json"), path.with_suffix(".json"))
    else:
        path.with_suffix(".json").unlink()
    with caplog.at_level(logging.WARNING, logger="cream.transfer.teacher_cache"):
        again = build("teacher.pt")
    (line,) = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert line.startswith(f"teacher cache {path} is not usable (") and line.endswith("rebuilding it")
    assert np.array_equal(np.array(again.array), reference)


def test_non_finite_values_in_a_cache_name_the_file(tmp_path):
    from cream.transfer.teacher_cache import TeacherTensors

    array = np.zeros((3, 64, 4, 4), np.float16)
    array[1, 0, 0, 0] = np.nan
    with pytest.raises(CreamError, match=rf"teacher cache {tmp_path / 'c.npy'} holds non-finite values"):
        TeacherTensors(array, tmp_path / "c.npy")({"index": torch.tensor([0, 1])}, torch.device("cpu"))

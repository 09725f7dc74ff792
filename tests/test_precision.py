"""Precision follows the hardware (issue 28): auto is bf16 only where the CPU runs it natively, an explicit
bf16 without it runs after one warning line, a value Lightning does not know is one line; the ISA detection,
with the CPU's facts mocked both ways."""

from __future__ import annotations

import logging

import pytest
import torch
from omegaconf import open_dict

from cream import device
from cream.errors import CreamError
from cream.settings.training import train_settings

AMX_FLAGS = frozenset("fpu avx2 fma avx512f avx512_vnni avx512_bf16 amx_bf16 amx_int8 amx_tile".split())
ZEN3_FLAGS = frozenset("fpu sse4_2 avx avx2 fma f16c bmi2".split())


@pytest.fixture(params=[True, False], ids=["native_bf16", "no_bf16"])
def native(request, monkeypatch):
    monkeypatch.setattr(device, "bf16_supported", lambda: request.param)
    monkeypatch.setattr(device, "cpu_flags", lambda: AMX_FLAGS if request.param else ZEN3_FLAGS)
    return request.param


def test_auto_training_precision_is_bf16_only_where_native(native):
    value, why = device.training_precision("auto", "cpu")
    assert value == ("bf16-mixed" if native else "32-true")
    assert ("has native bf16" if native else "has no native bf16") in why


def test_explicit_bf16_without_native_bf16_runs_after_one_warning(native, caplog):
    with caplog.at_level(logging.WARNING, logger="cream.device"):
        value, _ = device.training_precision("bf16-mixed", "cpu")
    assert value == "bf16-mixed"  # it still runs as asked
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    if native:
        assert warnings == []
    else:
        (line,) = warnings
        assert "no native bf16" in line and "8x slower" in line and "trainer.precision=auto" in line
        assert "avx2, fma" in line and "\n" not in line


def test_explicit_fp32_is_kept_and_unknown_values_are_one_line(native):
    assert device.training_precision("32-true", "cpu")[0] == "32-true"
    assert device.training_precision(32, "cpu")[0] == "32"  # Lightning's int alias, as a string
    with pytest.raises(CreamError, match=r"trainer.precision='bf17' is not a precision Lightning") as err:
        device.training_precision("bf17", "cpu")
    assert "32-true" in str(err.value) and "\n" not in str(err.value)


def test_inference_precision_follows_the_cpu(native, caplog):
    cpu_device = torch.device("cpu")
    assert device.inference_precision("auto", cpu_device) == ("bf16" if native else "fp32")
    assert device.inference_precision("fp32", cpu_device) == "fp32"
    with caplog.at_level(logging.WARNING, logger="cream.device"):
        assert device.inference_precision("bf16", cpu_device) == "bf16"  # emulated, but as asked
    assert any("emulates" in r.getMessage() for r in caplog.records) != native
    with pytest.raises(CreamError, match=r"unknown precision 'int4' \(valid: auto, bf16, fp32\)"):
        device.inference_precision("int4", cpu_device)


def test_isa_detection(native):
    flags = device.isa()
    assert ("amx_int8" in flags and "avx512_bf16" in flags) == native and "avx2" in flags
    assert device.native_int8_dot() == native  # AVX2 alone has no int8 dot-product instruction
    assert device.describe()["native_bf16"] == native


def test_the_real_cpu_is_described():
    info = device.describe()
    assert info["cpu"] and info["cores"] >= 1 and info["native_bf16"] in (True, False)
    assert set(info["isa"]) <= set(device.ISA_FLAGS)


def test_train_resolves_auto_and_says_so(make_cfg, native, capsys):
    cfg = make_cfg(["debug=fast"])
    with open_dict(cfg):
        cfg.trainer.precision = "auto"
    s = train_settings(cfg)
    record = s.precision
    assert s.trainer["precision"] == record["trainer"] == ("bf16-mixed" if native else "32-true")
    assert s.run_config["trainer"]["precision"] == record["trainer"]  # as the checkpoint records it
    assert cfg.trainer.precision == "auto"  # the composed config is not changed
    assert capsys.readouterr().out.startswith(f"precision: {record['trainer']} (auto: this CPU")


def test_the_cpu_trainer_asks_for_auto(make_cfg):
    assert make_cfg([]).trainer.precision == "auto"

"""Ready-to-run TensorRT timing bundles: run.sh (versions, power mode, clocks, trtexec build + time), the
ONNX files, the int8 calibration batch and the stdlib-only log parser that writes Table V. run.sh is
templates/run.sh with the profile's values and the per-model build and timing lines filled in."""

from __future__ import annotations

import re
import shlex
import shutil
from importlib import resources
from pathlib import Path
from typing import Any

from cream.export import trtexec_log
from cream.export.profiles import parse_version
from cream.io import atomic_write_bytes, atomic_write_json
from cream.settings.nodes import to_dict

PARSER_NAME = "parse_trtexec.py"

TEMPLATE = "run.sh"  # in cream/export/templates/: bash with @KEY@ placeholders, valid bash as it is
_PLACEHOLDER = re.compile(r"@([A-Z][A-Z_]*)@")


def render_template(name: str, values: dict[str, str]) -> str:
    """The template `name` with each @KEY@ replaced by values[KEY] in one pass (a value is never re-read for
    placeholders); a placeholder without a value, or a value without its placeholder, is a bug here."""
    text = (resources.files("cream.export") / "templates" / name).read_text(encoding="utf-8")
    used = set(_PLACEHOLDER.findall(text))
    if used != set(values):
        raise ValueError(f"template {name}: placeholders {sorted(used)} but values for {sorted(values)}")
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], text)


_FLAGS = {
    "fp32": "",
    "fp16": "--fp16",
    "int8": "--int8 --fp16",  # explicit Q/DQ model: scales from the calibration batch
    "int8-uncalibrated": "--int8 --fp16",  # plain model: random scales, speed only
}


def _runs(profile: Any, label: str, onnx_name: str, qdq_name: str | None) -> list[str]:
    lines = [f"# --- {label} ---"]
    jobs = []
    for precision in profile.precisions:
        if precision not in _FLAGS:
            continue
        if precision == "int8":
            if qdq_name:
                jobs.append(("int8", qdq_name, _FLAGS["int8"]))
            jobs.append(("int8-uncalibrated", onnx_name, _FLAGS["int8-uncalibrated"]))
        else:
            jobs.append((precision, onnx_name, _FLAGS[precision]))
    for core in range(int(profile.dla_cores)):
        if "fp16" in profile.precisions:
            jobs.append((f"fp16-dla{core}", onnx_name, f"--fp16 --useDLACore={core} --allowGPUFallback"))
    for tag, onnx, flags in jobs:
        engine = f"engines/student_{label}_{tag}.engine"
        dla = flags.split("--useDLACore")[1].split()[0] if "--useDLACore" in flags else ""
        time_flags = f"--useDLACore{dla}" if dla else "--useCudaGraph"
        lines.append(f"build {shlex.quote(onnx)} {engine} logs/build_{label}_{tag}.log {flags} && \\")
        lines.append(f"  timeit {engine} {label}_{tag} {time_flags}")
    return lines


def _build_opts(profile: Any) -> str:
    """Workspace and build-only flags as this TensorRT's trtexec spells them (8.2 predates memPoolSize)."""
    version = parse_version(profile.tensorrt) or (10, 0)
    mib = int(profile.workspace_mib)
    if version < (8, 4):
        return f"--workspace={mib} --buildOnly"
    return f"--memPoolSize=workspace:{mib} " + ("--buildOnly" if version < (8, 5) else "--skipInference")


def write_bundle(
    out_dir: str | Path, profile: Any, models: list[dict[str, Any]], source: dict[str, Any] | None = None
) -> Path:
    """models: [{"label": "640x480", "onnx": "student_640x480.onnx", "qdq": name | None}, ...] in out_dir
    (with anything else to record of them); source: the checkpoint they came from, recorded in bundle.json."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    body = [line for m in models for line in _runs(profile, m["label"], m["onnx"], m.get("qdq"))]
    script = render_template(
        TEMPLATE,
        {
            "NAME": str(profile.name),
            "DESCRIPTION": str(profile.description or profile.kind),
            "RUNS": str(int(profile.timed_runs)),
            "WARMUP": str(int(profile.warmup_ms)),
            "IS_JETSON": str(int(profile.kind == "jetson")),
            "MODE": shlex.quote(str(profile.nvpmodel_mode if profile.nvpmodel_mode is not None else "")),
            "MODE_NAME": shlex.quote(str(profile.nvpmodel_name or "")),
            "TENSORRT": shlex.quote(str(profile.tensorrt or "")),
            "BUILD_OPTS": _build_opts(profile),
            "JOBS": "\n".join(body),
            "PARSER": PARSER_NAME,
        },
    )
    atomic_write_bytes(out / "run.sh", script.encode())
    (out / "run.sh").chmod(0o755)
    shutil.copyfile(trtexec_log.__file__, out / PARSER_NAME)
    atomic_write_json(out / "bundle.json", {"profile": _plain(profile), **(source or {}), "models": models})
    return out


def write_block_bundle(
    out_dir: str | Path, profile: Any, labels: list[str], table_script: str | Path
) -> Path:
    """run_blocks.sh and latency_table.py (`table_script`, prune.py's stdlib-only table writer) beside run.sh:
    trtexec times the blocks/*.onnx files on the device and writes one prune.py latency table per resolution
    (labels: W x H)."""
    out = Path(out_dir)
    precision = "fp16" if "fp16" in profile.precisions else "fp32"
    script = render_template(
        "run_blocks.sh",
        {
            "NAME": str(profile.name),
            "PRECISION": precision,
            "FLAGS": _FLAGS[precision],
            "RUNS": str(int(profile.timed_runs)),
            "WARMUP": str(int(profile.warmup_ms)),
            "RESOLUTIONS": " ".join(labels),
        },
    )
    atomic_write_bytes(out / "run_blocks.sh", script.encode())
    (out / "run_blocks.sh").chmod(0o755)
    shutil.copyfile(table_script, out / "latency_table.py")
    return out / "run_blocks.sh"


def _plain(profile: Any) -> dict[str, Any]:
    from dataclasses import asdict, is_dataclass

    return asdict(profile) if is_dataclass(profile) else dict(to_dict(profile))

"""The installable package: every subpackage is listed for the wheel, and a wheel install runs the commands
from any folder with the configs it ships (python -m cream <command>)."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from cream.__main__ import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_lists_every_package_and_every_root_script_is_a_command():
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    found = sorted(
        ".".join(p.parent.relative_to(ROOT / "src").parts) for p in (ROOT / "src/cream").rglob("__init__.py")
    )
    assert sorted(set(listed) - {"cream.conf"}) == found
    scripts = {p.stem for p in ROOT.glob("*.py")}
    assert scripts == set(COMMANDS)
    for name in scripts:
        assert f'launch("{name}")' in (ROOT / f"{name}.py").read_text()


def test_an_unknown_command_is_one_line():
    done = subprocess.run([sys.executable, "-m", "cream", "trian"], capture_output=True, text=True)
    assert done.returncode == 2
    usage = f"python -m cream <{'|'.join(COMMANDS)}> [key=value ...]"
    assert done.stderr.strip() == f"error: unknown command 'trian': {usage}"


@pytest.mark.slow
def test_a_wheel_install_runs_a_command_from_any_folder(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path / "dist")],
        check=True, capture_output=True, cwd=tmp_path,
    )  # fmt: skip
    wheel = next((tmp_path / "dist").glob("cream-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "site")
    shipped = {n.removeprefix("cream/conf/") for n in names if n.startswith("cream/conf/")}
    assert shipped == {str(p.relative_to(ROOT / "conf")) for p in (ROOT / "conf").rglob("*.yaml")}
    assert "cream/export/templates/run.sh" in names
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("CREAM_ROOT", "PYTHONPATH")}
    env.update(PYTHONPATH=str(tmp_path / "site"), WANDB_SILENT="true")
    where = subprocess.run(
        [sys.executable, "-c", "import cream.settings.hardware as c; print(c.__file__); print(c.CONF_DIR)"],
        capture_output=True, text=True, cwd=work, env=env, check=True,
    ).stdout.split()  # fmt: skip
    assert where == [str(tmp_path / "site/cream/settings/hardware.py"), str(tmp_path / "site/cream/conf")]
    args = ["ckpt=null", "hardware=tx2", "resolutions=[[48,64]]", "calib_images=0", "parity_tol=null"]
    done = subprocess.run(
        [sys.executable, "-m", "cream", "export", *args], capture_output=True, text=True, cwd=work, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    exported = list((work / "logs/export").rglob("*.onnx"))
    assert exported and (exported[0].parent / "run.sh").is_file()

"""One way to register: the Registry type, and every table of pluggable parts in cream is one."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import cream
from cream.data import datamodule_classes
from cream.errors import CreamError
from cream.losses import DEPTH_LOSSES
from cream.models import ARCHS, NetworkError
from cream.models.peers import PEERS
from cream.pose import slam_backends
from cream.pose.sources import SOURCES
from cream.regime_table import REGIMES
from cream.regimes import REGIME_MODULES
from cream.registry import Registry, UnknownName
from cream.runtime import backends
from cream.settings.dataset_schemas import DATASET_SCHEMAS


def test_register_directly_and_as_a_decorator_and_read_in_registration_order():
    reg: Registry[object] = Registry("widget")
    reg.register("b", 2)

    @reg.register("a")
    def made() -> int:
        return 1

    assert made() == 1 and reg["a"] is made and reg.lookup("b") == 2
    assert reg.names() == ("b", "a") and list(reg) == ["b", "a"] and len(reg) == 2
    assert reg.items() == (("b", 2), ("a", made)) and reg.values() == (2, made)
    assert "a" in reg and "c" not in reg and ["a"] not in reg  # an unhashable value is just not a name
    with pytest.raises(ValueError, match="widget 'a' is registered twice"):
        reg.register("a", 3)
    assert Registry("widget", {"x": 1}).names() == ("x",) == Registry("widget", [("x", 1)]).names()


def test_an_unknown_name_is_one_line_with_the_kind_the_name_and_the_sorted_choices():
    reg = Registry("widget", {"zeta": 1, "alpha": 2}, hint="or a file path")
    with pytest.raises(UnknownName) as err:
        reg["beta"]
    assert str(err.value) == "unknown widget 'beta' (valid: alpha, zeta, or a file path)"
    assert isinstance(err.value, CreamError) and isinstance(err.value, ValueError)
    with pytest.raises(UnknownName) as err:
        reg.lookup(None, where="in widgets", also=("auto",))
    assert str(err.value) == "unknown widget None in widgets (valid: auto, alpha, zeta, or a file path)"
    with pytest.raises(NetworkError, match=r"^unknown net 'x' \(valid: a\)$"):
        Registry("net", {"a": 1}, error=NetworkError).lookup("x")


def test_callers_cannot_change_a_registry():
    reg = Registry("widget", {"a": 1})
    with pytest.raises(TypeError):
        reg["b"] = 2  # type: ignore[index]
    with pytest.raises(TypeError):
        del reg["a"]  # type: ignore[attr-defined]
    names, items = reg.names(), reg.items()
    assert isinstance(names, tuple) and isinstance(items, tuple)  # copies: nothing to mutate
    assert not hasattr(reg, "update") and not hasattr(reg, "pop") and reg.names() == ("a",)


# The tables of pluggable parts, each a Registry (a config key names one of its parts).
REGISTRIES = {
    "ARCHS": ARCHS,
    "datamodule_classes()": datamodule_classes(),
    "DATASET_SCHEMAS": DATASET_SCHEMAS,
    "DEPTH_LOSSES": DEPTH_LOSSES,
    "REGIMES": REGIMES,
    "REGIME_MODULES": REGIME_MODULES,
    "PEERS": PEERS,
    "runtime BACKENDS": backends.BACKENDS,
    "runtime FRAME_BACKENDS": backends.FRAME_BACKENDS,
    "SLAM BACKENDS": slam_backends.BACKENDS,
    "SOURCES": SOURCES,
}


@pytest.mark.parametrize("name", sorted(REGISTRIES))
def test_every_table_of_parts_is_a_registry(name):
    reg = REGISTRIES[name]
    assert isinstance(reg, Registry) and len(reg) > 0 and reg.kind
    with pytest.raises(CreamError, match=rf"^unknown {reg.kind} 'no_such_part' .*\(valid: "):
        reg["no_such_part"]


def test_the_dataset_and_regime_tables_agree():
    assert set(datamodule_classes()) == set(DATASET_SCHEMAS)
    assert set(REGIME_MODULES) == set(REGIMES)  # one LightningModule per regime
    assert set(backends.FRAME_BACKENDS) < set(backends.BACKENDS)


def cream_modules():
    for info in pkgutil.walk_packages(cream.__path__, "cream."):
        yield importlib.import_module(info.name)


def test_no_public_name_to_part_dict_is_left_outside_a_registry():
    """A public module-level dict from names to classes or functions is a table of parts: a Registry."""
    found = []
    for module in cream_modules():
        for name, value in vars(module).items():
            if name.startswith("_") or not isinstance(value, dict) or not value:
                continue
            parts = all(inspect.isclass(v) or inspect.isfunction(v) for v in value.values())
            if parts and all(isinstance(k, str) for k in value):
                found.append(f"{module.__name__}.{name}")
    assert not found, f"make these Registry tables (cream.registry): {found}"

"""The registry of process-global caches (servogen.util.process_caches): every cache is
registered, clear_all() empties them all, and no cache is keyed by id()."""

from __future__ import annotations

import gc
import importlib
import pkgutil

import pytest

import servogen
from servogen.util import process_caches

# module-level containers that start empty but are not caches
NOT_CACHES = {
    ("servogen.util.interrupt", "_ACTIVE"),       # the stop requests being handled
    ("servogen.sim.mjcf", "_mujoco_warnings"),    # MuJoCo's warnings of the current call
}


def _modules():
    for m in pkgutil.walk_packages(servogen.__path__, "servogen."):
        if m.name.endswith("__main__"):
            continue
        try:
            yield importlib.import_module(m.name)
        except ImportError:  # an optional extra that is not installed
            continue


def test_every_empty_module_level_container_is_a_registered_cache():
    modules = list(_modules())
    registered = {id(c) for c in process_caches._REGISTRY.values()}
    stray = []
    for mod in modules:
        for name, value in vars(mod).items():
            if (isinstance(value, (dict, list, set)) and not value and not name.startswith("__")
                    and id(value) not in registered and (mod.__name__, name) not in NOT_CACHES):
                stray.append(f"{mod.__name__}.{name}")
    assert not stray, f"process caches not made by process_cache(): {stray}"
    assert len(process_caches.registered()) >= 8


def test_clear_all_empties_every_cache():
    from servogen.codegen.compile import source_hash
    from servogen.control.laws import get_law

    source_hash()
    get_law("pd-gravity")
    assert sum(process_caches.registered().values()) >= 2
    process_caches.clear_all()
    assert set(process_caches.registered().values()) == {0}
    assert source_hash() == source_hash()  # rebuilt on demand


def test_names_are_unique():
    with pytest.raises(ValueError, match="registered already"):
        process_caches.process_cache("sim.fused.graphs")


def test_the_plant_step_cache_goes_with_its_model():
    from servogen.sim import rk4_plant

    class Model:
        pass

    m = Model()
    rk4_plant._STEPS.setdefault(m, {})[(1e-3, 10, 0.01)] = "step"
    n = len(rk4_plant._STEPS)
    del m
    gc.collect()
    assert len(rk4_plant._STEPS) == n - 1

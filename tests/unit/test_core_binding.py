"""The compiled core is importable from the installed package, matches its version, and its
named defaults are those the Python settings state."""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import rehabarm
from rehabarm import _core
from rehabarm.control.devices import SimDevice
from rehabarm.control.emulator import EmulatorSettings
from rehabarm.control.settings import CouplingSettings


def test_core_imports_from_the_installed_package() -> None:
    core = importlib.import_module("rehabarm._core")
    assert Path(core.__file__).parent == Path(rehabarm.__file__).parent
    assert core.core_version() == rehabarm.__version__ == core.__version__


def test_package_is_installed_not_the_source_tree() -> None:
    # the tests exercise what a user gets from `pip install .`, not python/ in the checkout
    assert "site-packages" in Path(rehabarm.__file__).parts


def test_typed_package_ships_its_stub() -> None:
    here = Path(rehabarm.__file__).parent
    assert (here / "py.typed").is_file()
    assert (here / "_core.pyi").is_file()


def test_public_api_names_resolve() -> None:
    missing = [name for name in rehabarm.__all__ if not hasattr(rehabarm, name)]
    assert missing == []
    assert rehabarm.__all__ == sorted(rehabarm.__all__, key=lambda n: (not n.isupper(), n))


def python_defaults() -> dict[str, float]:
    """The Python settings' defaults that the core states too, under the core's names."""
    coupling = CouplingSettings()
    emulator = EmulatorSettings()
    return {
        "coupling_stiffness_n_m": coupling.stiffness_n_m,
        "coupling_damping_ns_m": coupling.damping_ns_m,
        "coupling_max_force_n": coupling.max_force_n,
        "sim_lag_s": SimDevice().lag_s,
        "emulator_rate_hz": emulator.rate_hz,
        "emulator_loss": emulator.loss,
        "emulator_duration_s": emulator.duration_s,
        "emulator_peer_timeout_s": emulator.peer_timeout_s,
        "emulator_clock_offset_s": emulator.clock_offset_s,
        "emulator_clock_drift_ppm": emulator.clock_drift_ppm,
        "emulator_clock_fault_at_s": emulator.clock_fault_at_s,
    }


def test_core_defaults_are_named_finite_numbers() -> None:
    core = _core.core_defaults()
    assert {"coupling_stiffness_n_m", "supervisor_ramp_s", "sim_lag_s"} <= set(core)
    assert all(isinstance(v, float) and math.isfinite(v) for v in core.values())


def test_python_settings_agree_with_the_core_defaults() -> None:
    core = _core.core_defaults()
    ours = python_defaults()
    assert set(ours) <= set(core), f"names the core does not state: {set(ours) - set(core)}"
    assert {name: core[name] for name in ours} == ours

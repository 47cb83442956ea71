"""The compiled core is importable from the installed package and matches its version."""

from __future__ import annotations

import importlib
from pathlib import Path

import rehabarm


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

"""Type stubs of the compiled core, rehabarm._core (checked by mypy.stubtest in make test)."""

__all__ = ["__version__", "core_version"]

__version__: str

def core_version() -> str:
    """Version of the compiled core; rehabarm refuses to import a core of another version."""

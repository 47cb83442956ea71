"""Type stubs of the compiled core, rehabarm._core (checked by mypy.stubtest in make test)."""

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ControlLoop",
    "RepulsiveField",
    "__version__",
    "core_defaults",
    "core_version",
    "emulate",
    "fault_causes",
    "simulate",
    "write_samples_csv",
]

__version__: str

class _Subject(Protocol):
    """A virtual subject (rehabarm.control.devices.VirtualSubject)."""

    @property
    def fm_ue(self) -> Mapping[str, float]: ...
    @property
    def effort_n(self) -> float | None: ...
    @property
    def seed(self) -> int: ...

class _Task(Protocol):
    """A task of a round (rehabarm.control.tasks): its kind, reach, trace or rest."""

    @property
    def kind(self) -> str: ...

def core_version() -> str:
    """Version of the compiled core; rehabarm refuses to import a core of another version."""

def fault_causes() -> list[str]:
    """The names of the supervisor's fault causes, in the order of its checks."""

def core_defaults() -> dict[str, float]:
    """The core's named defaults (SI units in the name), for the settings that must agree."""

@final
class RepulsiveField:
    """The repulsive field of Eq 5-7 on one boundary polygon (see rehabarm.field.repulsive)."""

    def __new__(
        cls,
        boundary_m: NDArray[np.float64],
        reference_m: NDArray[np.float64],
        eta_per_m2: float,
        d0_m: float,
        gain_nm: float,
    ) -> RepulsiveField: ...
    def with_params(self, eta_per_m2: float, d0_m: float, gain_nm: float) -> RepulsiveField: ...
    @property
    def eta_per_m2(self) -> float: ...
    @property
    def d0_m(self) -> float: ...
    @property
    def gain_nm(self) -> float: ...
    @property
    def peak_distance_m(self) -> float: ...
    @property
    def area_m2(self) -> float: ...
    @property
    def reference_m(self) -> NDArray[np.float64]: ...
    @property
    def vertices_m(self) -> NDArray[np.float64]: ...
    def ray_exit(self, angles_rad: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def query(
        self, points_m: NDArray[np.float64]
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.bool_],
    ]: ...

def simulate(
    bench: Mapping[str, Any],
    controller: Mapping[str, Any],
    subject: _Subject,
    lag_s: float,
    rounds: Sequence[tuple[_Task, _Task, float]],
) -> dict[str, Any]: ...
def write_samples_csv(
    path: str,
    header: str,
    sides: tuple[str, str],
    round: NDArray[np.int64],
    t_s: NDArray[np.float64],
    position_m: NDArray[np.float64],
    force_human_n: NDArray[np.float64],
    force_rep_n: NDArray[np.float64],
) -> None:
    """Write a simulated run's samples as CSV (rehabarm.session.simulate.SimResult.write_csv)."""

def emulate(
    host: str,
    port: int,
    start_m: list[list[float]],
    travel_m: list[list[list[float]]],
    settings: object,
    on_listen: Callable[[], None] | None = None,
) -> dict[str, int]: ...

@final
class ControlLoop:
    """The loop thread of the core (see rehabarm.control.ControlLoop)."""

    def __new__(
        cls,
        bench: Mapping[str, Any],
        controller: Mapping[str, Any],
        device: object,
        run: Mapping[str, Any],
        schedule: Sequence[tuple[_Task, _Task]] = ...,
    ) -> ControlLoop: ...
    def command(self, name: str) -> str: ...
    def command_timed(self, name: str) -> tuple[str, float]: ...
    def set_levels(self, handle: int, k: float, eta: float) -> str: ...
    def set_coupling(self, leader: int | None) -> str: ...
    def begin_round(self, round: int) -> str: ...
    def heartbeat(self) -> None: ...
    def advance(self, ticks: int) -> dict[str, NDArray[Any]]: ...
    def drain(self, max_samples: int = 1000000) -> dict[str, NDArray[Any]]: ...
    def latest(self) -> dict[str, Any] | None: ...
    def faults(self) -> list[dict[str, Any]]: ...
    @property
    def finished(self) -> bool: ...
    def close(self) -> dict[str, Any] | None: ...

"""What Python passes to the core (``rehabarm._core``): the bench and the controller, each a
mapping with named entries that the binding reads into a struct of the same names
(``crates/rehabarm-py/src/args.rs``). The settings models and the devices cross as they are.

The bench is each handle's field boundary (the workspace), an interior reference point, its
hard wall (the boundary grown by the robot's ``limits.wall_margin_mm``), its travel and where
the simulated handle starts, device frame, metres.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from rehabarm.control.settings import CouplingSettings, FieldSettings, LoopSettings
from rehabarm.control.tasks import Task
from rehabarm.field.repulsive import interior_reference
from rehabarm.model.bench import BenchLimits, Setup
from rehabarm.model.subject import SIDES
from rehabarm.model.workspace import Workspace

__all__ = ["core_bench", "core_controller", "task_starts"]


def core_bench(
    workspaces: Mapping[str, Workspace],
    setup: Setup,
    wall_margin_mm: float,
    start_m: ArrayLike | None = None,
) -> dict[str, Any]:
    """The bench as the core takes it (``boundaries``, ``references``, ``walls``,
    ``travel_m``, ``start_m``): each side's field boundary, its interior reference, the hard
    wall (the boundary grown by `wall_margin_mm`), the handle travel, and where each simulated
    handle starts, (2, 3) [m] (default: its reference point on the bench's plane)."""
    boundaries, references, walls = [], [], []
    for side in SIDES:
        boundary = np.ascontiguousarray(workspaces[side].boundary_m)
        boundaries.append(boundary)
        references.append(interior_reference(boundary).tolist())
        wall = orient(Polygon(boundary).buffer(wall_margin_mm * 1e-3, join_style="mitre"))
        walls.append(np.ascontiguousarray(np.asarray(wall.exterior.coords)[:-1]))
    return {
        "boundaries": (boundaries[0], boundaries[1]),
        "references": references,
        "walls": (walls[0], walls[1]),
        "travel_m": [setup.travel_m(s).tolist() for s in SIDES],
        "start_m": (
            [[*references[h], setup.plane_z_m] for h in range(2)]
            if start_m is None
            else np.asarray(start_m, dtype=float).reshape(2, 3).tolist()
        ),
    }


def task_starts(tasks: Sequence[Task], plane_z_m: float) -> list[list[float]]:
    """Where each handle's task begins, on the bench's plane, (2, 3) [m]."""
    return [[*t.start_m, plane_z_m] for t in tasks]


def core_controller(
    k: Sequence[float],
    eta: Sequence[float],
    limits: BenchLimits,
    field: FieldSettings,
    coupling: CouplingSettings,
    loop: LoopSettings,
) -> dict[str, Any]:
    """The controller as the core takes it: each handle's first k [(m/s)/N] and eta [1/m^2]
    (left, right), the supervisor's limits in SI (:meth:`BenchLimits.core`) and the field's,
    the coupling's and the loop's settings."""
    return {
        "k": [float(v) for v in k],
        "eta": [float(v) for v in eta],
        "limits": limits.core(),
        "field": field,
        "coupling": coupling,
        "loop": loop,
    }

"""The tasks of a round as the core takes them, and the bench as the core takes it.

A task is a tuple the simulated subject reads (``crates/rehabarm-sim``): a reach between two
points in a duration, a trace along a closed path at a speed, or a rest. The bench is each
handle's field boundary (the workspace), its interior reference, its hard wall (the boundary
grown by the robot's ``limits.wall_margin_mm``) and its travel, device frame, metres.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, cast

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from rehabarm.errors import InputError
from rehabarm.field.repulsive import interior_reference
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES
from rehabarm.model.workspace import Workspace

__all__ = ["REST", "core_bench", "task_tuple", "trace_path"]


def task_tuple(kind: str, points: ArrayLike, value: float, start_s: float) -> tuple[Any, ...]:
    """A task as the core takes it: ("reach", [from, to], duration_s, start_s), ("trace",
    path, speed_m_s, start_s) or ("rest", [], 0, 0); points in metres, device frame."""
    return (kind, np.asarray(points, dtype=float).tolist(), float(value), float(start_s))


REST: tuple[Any, ...] = ("rest", [], 0.0, 0.0)


def trace_path(ws: Workspace, inset_m: float, clockwise: bool) -> NDArray[np.float64]:
    """The closed path `inset_m` inside the workspace boundary, in the given direction as seen
    from above, as points 10 mm apart (m)."""
    inner = ws.polygon.buffer(-inset_m, join_style="round")
    if inner.is_empty or inner.geom_type != "Polygon":
        raise InputError(f"trace_inset_mm {inset_m * 1e3:g}: no path that far inside the workspace")
    # a negative inset (a path outside the boundary) keeps the boundary's shape
    inner = cast(Polygon, inner.simplify(1e-4))  # a polygon simplifies to a polygon
    ring = orient(inner, sign=-1.0 if clockwise else 1.0).exterior
    return np.asarray(shapely.segmentize(ring, 0.01).coords)[:-1]


def core_bench(
    workspaces: Mapping[str, Workspace], setup: Setup, wall_margin_mm: float
) -> dict[str, Any]:
    """The bench as the core takes it (``boundaries``, ``references``, ``walls``,
    ``travel_m``): each side's field boundary, its interior reference, the hard wall (the
    boundary grown by `wall_margin_mm`) and the handle travel, device frame, metres."""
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
    }

"""The subject-specific interactive workspace of each handle (Eq 1-4, Figure 3).

A :class:`Workspace` is the planar section, at the handle height, of the set of grip positions
that the 7-DOF arm reaches within its joint ranges, intersected with the handle's travel, in the
device frame. :func:`build_workspace` makes one:

1. **Sample** the joint ranges (seeded; one generator stream per side).
2. **Section** at the handle plane ``z = setup.plane_z_m``, exactly: joints 2..7 are sampled
   and joint 1 is solved in closed form so that the grip lies on the plane (joint 1 turns the
   grip about a fixed axis, so its height is ``A cos q1 + B sin q1 + C``); each sample gives up
   to two section points. Cutting a slab ``|z - h| < 5 mm`` out of plain samples instead keeps
   about 0.3 % of them; the tests use such a slab as an independent oracle. Half the samples
   are uniform; the other half are drawn in rounds around the configurations on the current
   edge of the section (:func:`reach_region`), which fills in its slowly-sampled edge.
3. **Boundary**: mark the section points on an occupancy grid of ``resolution_mm`` cells, close
   one-cell gaps, fill holes, keep the largest connected region, trace its contour (marching
   squares, scikit-image, on the region blurred by one cell so that the contour is smooth rather
   than a staircase of cells), then offset it inwards by one cell. The grid marks whole cells,
   so its contour lies up to one cell beyond the sampled points; the inward offset makes the
   boundary conservative: it lies inside the sampled reachable region, within a cell of its edge.
4. **Travel**: intersect with the handle's travel rectangle (shapely).

Inside, everything is in metres; ``*_mm`` properties and the JSON file speak millimetres. The
JSON document is what ``rehabarm workspace --json`` prints: ``{"frame": "device", "left": {...},
"right": {...}}``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient
from skimage import measure

from rehabarm.errors import InputError, WorkspaceError
from rehabarm.model.arm import ArmModel, arm_model
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES, Side, Subject, check_side

__all__ = [
    "FORMAT",
    "Workspace",
    "build_workspace",
    "build_workspaces",
    "load_workspaces",
    "reach_region",
    "save_workspaces",
    "section_points",
    "workspaces_document",
]

FORMAT = "rehabarm.workspace/1"
FloatArray = NDArray[np.float64]

_CHUNK = 1 << 17  # samples per batch: bounds memory at any sample count


@dataclass(frozen=True, eq=False)
class Workspace:
    """One handle's workspace: a simple polygon in the device frame (immutable).

    Parameters
    ----------
    side : {"left", "right"}
    boundary_m : array_like, shape (M, 2)
        Vertices [m], device frame, counter-clockwise, ring not closed.
    plane_z_m : float
        Height of the section (device z, downwards) [m].
    resolution_m, samples, seed :
        How it was built (kept for the record and for a rebuild).
    """

    side: Side
    boundary_m: FloatArray
    plane_z_m: float = 0.0
    resolution_m: float = 0.005
    samples: int = 0
    seed: int = 0
    frame: str = "device"
    _polygon: Polygon = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_side(self.side)
        b = np.array(self.boundary_m, dtype=float)
        if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 3:
            raise WorkspaceError(f"boundary: expected shape (M >= 3, 2), got {b.shape}")
        if not np.all(np.isfinite(b)):
            raise WorkspaceError("boundary: expected finite vertices (found NaN or infinity)")
        poly = Polygon(b)
        if not poly.is_valid or poly.area <= 0.0:
            raise WorkspaceError(
                f"boundary: expected a simple polygon with positive area "
                f"({shapely.is_valid_reason(poly)})"
            )
        poly = orient(poly, sign=1.0)
        b = np.asarray(poly.exterior.coords)[:-1]
        b.setflags(write=False)
        object.__setattr__(self, "boundary_m", b)
        object.__setattr__(self, "_polygon", poly)

    # --- geometry ---------------------------------------------------------------------------
    @property
    def polygon(self) -> Polygon:
        """The boundary as a shapely polygon [m]."""
        return self._polygon

    @property
    def area_m2(self) -> float:
        """Area [m^2]."""
        return float(self._polygon.area)

    @property
    def centroid_m(self) -> FloatArray:
        """Geometric centre (area centroid) [m], shape (2,): the centre of Eq 5-6."""
        c = self._polygon.centroid
        return np.array([c.x, c.y])

    def contains(self, points_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point is inside (or on) the boundary.

        Parameters
        ----------
        points_m : array_like, shape (N, 2) or (2,)
            Device-frame positions [m].

        Returns
        -------
        ndarray of bool, shape (N,) (or a scalar for one point)
        """
        p = np.asarray(points_m, dtype=float)
        single = p.ndim == 1
        p = np.atleast_2d(p)
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"points_m: expected shape (N, 2) or (2,), got {np.shape(points_m)}")
        if not np.all(np.isfinite(p)):
            raise InputError("points_m: expected finite positions (found NaN or infinity)")
        inside = shapely.intersects_xy(self._polygon, p[:, 0], p[:, 1])
        return inside[0] if single else inside

    # --- millimetres at the edge ----------------------------------------------------------
    @property
    def boundary_mm(self) -> FloatArray:
        """Vertices [mm], shape (M, 2)."""
        return self.boundary_m * 1e3

    @property
    def centroid_mm(self) -> FloatArray:
        """Geometric centre [mm], shape (2,)."""
        return self.centroid_m * 1e3

    @property
    def area_mm2(self) -> float:
        """Area [mm^2]."""
        return self.area_m2 * 1e6

    # --- files ------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The side's JSON object: ``boundary_mm``, ``centroid_mm``, ``area_mm2`` and how it
        was built."""
        return {
            "boundary_mm": self.boundary_mm.tolist(),
            "centroid_mm": self.centroid_mm.tolist(),
            "area_mm2": self.area_mm2,
            "plane_z_mm": self.plane_z_m * 1e3,
            "resolution_mm": self.resolution_m * 1e3,
            "samples": self.samples,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, side: str, data: Mapping[str, Any]) -> Workspace:
        """Inverse of :meth:`to_dict` (only ``boundary_mm`` is required)."""
        if not isinstance(data, Mapping) or "boundary_mm" not in data:
            raise WorkspaceError(f"{side}: expected an object with 'boundary_mm'")
        try:
            boundary = np.asarray(data["boundary_mm"], dtype=float) * 1e-3
            return cls(
                side=check_side(side),
                boundary_m=boundary,
                plane_z_m=float(data.get("plane_z_mm", 0.0)) * 1e-3,
                resolution_m=float(data.get("resolution_mm", 5.0)) * 1e-3,
                samples=int(data.get("samples", 0)),
                seed=int(data.get("seed", 0)),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, WorkspaceError | InputError):
                raise
            raise WorkspaceError(f"{side}: malformed workspace ({exc})") from None


def save_workspaces(workspaces: Mapping[str, Workspace], path: str | Path) -> None:
    """Write workspaces (by side) as the JSON document of ``rehabarm workspace --json``."""
    Path(path).write_text(json.dumps(workspaces_document(workspaces)) + "\n", encoding="utf-8")


def workspaces_document(workspaces: Mapping[str, Workspace]) -> dict[str, Any]:
    """The JSON document ``{"frame": "device", "format": ..., "left": {...}, "right": {...}}``."""
    doc: dict[str, Any] = {"frame": "device", "format": FORMAT}
    for side, ws in workspaces.items():
        doc[check_side(side)] = ws.to_dict()
    return doc


def load_workspaces(path: str | Path) -> dict[str, Workspace]:
    """Read a JSON document written by :func:`save_workspaces` or ``rehabarm workspace --json``."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WorkspaceError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WorkspaceError(f"{path}: not a workspace JSON document ({exc})") from None
    if not isinstance(doc, dict) or doc.get("frame") != "device":
        raise WorkspaceError(f'{path}: expected a JSON object with "frame": "device"')
    out: dict[str, Workspace] = {}
    for side in SIDES:
        if side in doc:
            try:
                out[side] = Workspace.from_dict(side, doc[side])
            except WorkspaceError as exc:
                raise WorkspaceError(f"{path}: {exc}") from None
    if not out:
        raise WorkspaceError(f"{path}: expected a 'left' or 'right' workspace")
    return out


# --- building ---------------------------------------------------------------------------------

#: Refinement: the fraction of the samples drawn uniformly, then the spread of each refinement
#: round (a fraction of every joint's range) around configurations on the current boundary.
UNIFORM_FRACTION = 0.5
REFINE_SPREAD = (0.1, 0.03, 0.01)
_ELITE_CAP = 200_000


def _side_rng(seed: int, side: Side) -> np.random.Generator:
    """One independent generator stream per (seed, side)."""
    return np.random.default_rng(np.random.SeedSequence([seed, SIDES.index(side)]))


def _chunks(total: int) -> Iterator[int]:
    done = 0
    while done < total:
        n = min(_CHUNK, total - done)
        done += n
        yield n


def section_points(
    arm: ArmModel, plane_z_m: float, q_rest: FloatArray
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Grip positions on the plane ``z = plane_z_m``, solving joint 1 for each row of joints 2..7.

    The grip is ``base @ Rz(q1 + offset1) @ lever`` (:meth:`DHChain.first_joint_lever`), so its
    device z is ``A cos(t) + B sin(t) + C`` with ``t = q1 + offset1``, solved as ``t = phi +/-
    arccos((h - C) / R)``; solutions outside joint 1's range are dropped.

    Returns
    -------
    points : ndarray, shape (K, 2)
        Device-frame x, y of the grip [m]; every point lies exactly on the plane.
    rows : ndarray of int, shape (K,)
        The row of `q_rest` each point came from (K <= 2 N).
    """
    chain = arm.chain
    lever = chain.first_joint_lever(q_rest)
    rot, shift = chain.base[:3, :3], chain.base[:3, 3]
    r = rot[2]  # device z-row of the base rotation
    coef_a = r[0] * lever[:, 0] + r[1] * lever[:, 1]
    coef_b = r[1] * lever[:, 0] - r[0] * lever[:, 1]
    rhs = plane_z_m - shift[2] - r[2] * lever[:, 2]
    radius = np.hypot(coef_a, coef_b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = rhs / radius
    rows = np.flatnonzero(np.abs(ratio) <= 1.0)
    phi = np.arctan2(coef_b[rows], coef_a[rows])
    half = np.arccos(ratio[rows])
    assert chain.qlim is not None
    lo, hi = chain.qlim[0]
    points, sources = [], []
    for theta in (phi + half, phi - half):
        q1 = lo + np.mod(theta - chain.offset[0] - lo, 2.0 * np.pi)  # representative >= lo
        keep = q1 <= hi
        t = theta[keep]
        u = lever[rows[keep]]
        ct, st = np.cos(t), np.sin(t)
        in_frame0 = np.column_stack([ct * u[:, 0] - st * u[:, 1], st * u[:, 0] + ct * u[:, 1]])
        xy = in_frame0 @ rot[:2, :2].T + np.outer(u[:, 2], rot[:2, 2]) + shift[:2]
        points.append(xy)
        sources.append(rows[keep])
    return np.concatenate(points), np.concatenate(sources)


@dataclass(frozen=True)
class _Grid:
    """Square cells of `res` metres over ``[x0, x0 + nx res) x [y0, y0 + ny res)``."""

    x0: float
    y0: float
    res: float
    nx: int
    ny: int

    @classmethod
    def covering(cls, travel: FloatArray, res: float) -> _Grid:
        pad = 2 * res
        x0, y0 = travel[0, 0] - pad, travel[1, 0] - pad
        nx = math.ceil((travel[0, 1] + pad - x0) / res)
        ny = math.ceil((travel[1, 1] + pad - y0) / res)
        return cls(x0, y0, res, nx, ny)

    def cells(self, points: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Flat cell index of each point (in the grid padded by one cell), and which are in."""
        ix = np.floor((points[:, 0] - self.x0) / self.res).astype(np.intp)
        iy = np.floor((points[:, 1] - self.y0) / self.res).astype(np.intp)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return (ix + 1) * (self.ny + 2) + (iy + 1), inside

    def empty(self) -> NDArray[np.bool_]:
        return np.zeros((self.nx + 2, self.ny + 2), dtype=bool)

    def region(self, occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Close one-cell gaps, fill holes, keep the largest connected region."""
        grid = ndimage.binary_closing(occupied, structure=np.ones((3, 3), dtype=bool))
        grid = ndimage.binary_fill_holes(grid)
        labels, count = ndimage.label(grid)
        if count == 0:
            return grid
        sizes = np.bincount(labels.ravel())[1:]
        largest: NDArray[np.bool_] = labels == (1 + int(np.argmax(sizes)))
        return largest

    def polygon(self, region: NDArray[np.bool_]) -> Polygon:
        """Contour of a hole-free region (marching squares, smoothed) as a polygon [m]."""
        if not region.any():
            return Polygon()
        # a Gaussian blur of one cell keeps the 0.5 level on straight edges and turns the
        # staircase of the cells into a smooth sub-cell contour
        smooth = ndimage.gaussian_filter(region.astype(float), sigma=1.0, mode="constant")
        ring = max(measure.find_contours(smooth, 0.5), key=len)
        xy = np.column_stack(
            [self.x0 + (ring[:, 0] - 0.5) * self.res, self.y0 + (ring[:, 1] - 0.5) * self.res]
        )
        return _largest(shapely.make_valid(Polygon(xy)))


def _largest(geom: Any) -> Polygon:
    if geom.is_empty:
        return Polygon()
    if geom.geom_type == "Polygon":
        return cast(Polygon, geom)
    polys = [g for g in getattr(geom, "geoms", []) if g.geom_type == "Polygon"]
    return max(polys, key=lambda g: g.area) if polys else Polygon()


def reach_region(
    arm: ArmModel, plane_z_m: float, grid: _Grid, samples: int, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """Occupancy of the section of `arm`'s reach at ``z = plane_z_m`` on `grid`.

    Half the samples are uniform over the joint ranges; the rest are drawn in rounds around the
    configurations whose grips fall on the current region's edge (Gaussian, spread
    REFINE_SPREAD of each joint's range, clipped to the limits). Every point is a reachable grip
    within the limits, so refinement only fills in the true section faster, near its edge.
    """
    chain = arm.chain
    assert chain.qlim is not None
    lo, hi = chain.qlim[1:, 0], chain.qlim[1:, 1]
    occupied = grid.empty()
    flat = occupied.reshape(-1)
    n_uniform = max(1, int(samples * UNIFORM_FRACTION))
    rounds = [(n_uniform, 0.0)]
    per_round = (samples - n_uniform) // len(REFINE_SPREAD)
    rounds += [(per_round, spread) for spread in REFINE_SPREAD]
    rounds[-1] = (samples - n_uniform - per_round * (len(REFINE_SPREAD) - 1), REFINE_SPREAD[-1])
    elite_q = np.empty((0, chain.n_joints - 1))
    elite_xy = np.empty((0, 2))
    for n_round, spread in rounds:
        new_q, new_xy = [], []
        for n in _chunks(n_round):
            if spread == 0.0 or len(elite_q) == 0:
                q_rest = rng.uniform(lo, hi, size=(n, chain.n_joints - 1))
            else:
                parents = elite_q[rng.integers(len(elite_q), size=n)]
                step = rng.normal(0.0, 1.0, size=parents.shape) * (spread * (hi - lo))
                q_rest = np.clip(parents + step, lo, hi)
            xy, rows = section_points(arm, plane_z_m, q_rest)
            cells, inside = grid.cells(xy)
            flat[cells[inside]] = True
            # a cell whose 3x3 neighbourhood is occupied can never be on the edge again: keep
            # only the configurations that may still be (a few per cent of them)
            interior = ndimage.binary_erosion(occupied).reshape(-1)
            maybe_edge = inside & ~interior[cells * inside]
            new_q.append(q_rest[rows[maybe_edge]])
            new_xy.append(xy[maybe_edge])
        region = grid.region(occupied)
        edge = (region & ~ndimage.binary_erosion(region)).reshape(-1)
        cand_q = np.concatenate([elite_q, *new_q])
        cand_xy = np.concatenate([elite_xy, *new_xy])
        on_edge = edge[grid.cells(cand_xy)[0]]
        elite_q, elite_xy = cand_q[on_edge], cand_xy[on_edge]
        if len(elite_q) > _ELITE_CAP:
            pick = rng.choice(len(elite_q), size=_ELITE_CAP, replace=False)
            elite_q, elite_xy = elite_q[pick], elite_xy[pick]
    return grid.region(occupied)


def build_workspace(
    subject: Subject,
    setup: Setup,
    side: str,
    *,
    samples: int = 1_000_000,
    seed: int = 0,
    resolution_mm: float = 5.0,
) -> Workspace:
    """Build the workspace of one handle (Eq 1-4 of Miao et al. 2024; see the module docstring).

    Parameters
    ----------
    subject, setup : Subject, Setup
    side : {"left", "right"}
    samples : int
        Joint configurations drawn, 1e3 to 1e8 (default 1e6).
    seed : int
        Seed of the sampler; each side draws from its own stream of it.
    resolution_mm : float
        Occupancy-grid cell [mm], 0.5 to 50: the boundary lies within one cell inside the
        sampled reach.

    Examples
    --------
    >>> from rehabarm.model.subject import Subject
    >>> from rehabarm.model.bench import Setup
    >>> ws = build_workspace(Subject(height_mm=1765), Setup(), "left", samples=20_000)
    >>> bool(ws.contains([-0.4, 0.2]))
    True
    """
    s = check_side(side)
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer):
        raise InputError(f"samples: expected an integer, got {samples!r}")
    if not 1_000 <= samples <= 100_000_000:
        raise InputError(f"samples: expected 1000 <= samples <= 1e8, got {samples}")
    if not 0.5 <= resolution_mm <= 50.0:
        raise InputError(f"resolution_mm: expected 0.5 <= resolution_mm <= 50, got {resolution_mm}")
    arm = arm_model(subject, setup, s)
    plane = setup.plane_z_m
    res = resolution_mm * 1e-3
    travel = setup.travel_m(s)
    grid = _Grid.covering(travel, res)
    reach = grid.polygon(reach_region(arm, plane, grid, int(samples), _side_rng(seed, s)))
    conservative = _largest(reach.buffer(-res, join_style="mitre"))
    travel_box = box(travel[0, 0], travel[1, 0], travel[0, 1], travel[1, 1])
    region = _largest(conservative.intersection(travel_box))
    if region.is_empty or region.area < 25 * res**2:
        raise WorkspaceError(
            f"{s} arm: no reachable region at the handle height (z = {plane * 1e3:.0f} mm) inside"
            " the handle's travel; check d4_mm, handle_height_mm and the joint ranges"
        )
    region = cast(Polygon, region.simplify(0.1 * res))  # a polygon simplifies to a polygon
    return Workspace(
        side=s,
        boundary_m=np.asarray(region.exterior.coords)[:-1],
        plane_z_m=plane,
        resolution_m=res,
        samples=int(samples),
        seed=seed,
    )


def build_workspaces(subject: Subject, setup: Setup, **kwargs: Any) -> dict[str, Workspace]:
    """Both handles' workspaces, by side; keyword arguments as :func:`build_workspace`.

    The two sides are built in two threads (numpy releases the GIL in its array loops); each
    side has its own generator stream, so the result does not depend on the scheduling.
    """
    with ThreadPoolExecutor(max_workers=len(SIDES)) as pool:
        futures = {s: pool.submit(build_workspace, subject, setup, s, **kwargs) for s in SIDES}
        return {side: future.result() for side, future in futures.items()}

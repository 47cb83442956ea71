"""Compliant motion constraint: the repulsive field and the learning of eta (Eq 5-11).

:class:`RepulsiveField` is the Rust core's field (``rehabarm._core``) seen from Python, the same
code that runs in the 1 kHz loop, vectorised over points for figures and analysis. The learning
of eta, which runs between rounds, is here in Python: the force-line curvature of Eq 9-10 and the
:class:`EtaLearner` of Eq 8 and 11.

Units are SI: positions in metres (device frame), eta in 1/m^2, forces in newtons (see the
paper notes: with eta = 400..560 1/m^2 the field's scale ``1/sqrt(2 eta)`` is 30-35 mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Literal, NamedTuple

import numpy as np
import shapely
import shapely.ops
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Polygon

from rehabarm import _core
from rehabarm.errors import InputError
from rehabarm.workspace import Workspace

__all__ = [
    "EtaDecision",
    "EtaLearner",
    "FieldQuery",
    "ForceLine",
    "RepulsiveField",
    "force_line",
    "interior_reference",
    "max_curvature_distance_m",
]

FloatArray = NDArray[np.float64]


class FieldQuery(NamedTuple):
    """Everything one field query gives, per point."""

    force_n: FloatArray  #: (N, 2) repulsive force [N]
    potential: FloatArray  #: (N,) U of Eq 5-6
    obstacle_m: FloatArray  #: (N, 2) obstacle point O [m]
    distance_m: FloatArray  #: (N,) |P - O| [m]
    inside: NDArray[np.bool_]  #: (N,) inside the boundary


def interior_reference(boundary_m: ArrayLike) -> FloatArray:
    """The point the obstacle lines of Eq 5-6 pass through: the geometric centre if it is inside.

    The paper uses the workspace's geometric centre (area centroid). A non-convex region (a C
    shape) can have its centroid outside; then the pole of inaccessibility (the interior point
    farthest from the boundary, shapely's ``polylabel``) is used: well defined, inside, and the
    most central point in the sense that matters for a field that acts near the boundary.
    """
    vertices = np.asarray(boundary_m, dtype=float)
    if vertices.ndim != 2 or len(vertices) < 3 or not np.isfinite(vertices).all():
        return np.zeros(2)  # not a polygon: the core names what is wrong with it
    poly = Polygon(vertices)
    if not poly.is_valid or poly.area <= 0.0:
        return np.zeros(2)
    centre = poly.centroid
    scale = np.sqrt(poly.area)
    if poly.contains(centre) and poly.exterior.distance(centre) > 1e-3 * scale:
        return np.array([centre.x, centre.y])
    pole = shapely.ops.polylabel(poly, tolerance=1e-4 * scale)
    return np.array([pole.x, pole.y])


class RepulsiveField:
    """The repulsive field of Eq 5-7 on one boundary polygon (the Rust core's implementation).

    Inside the boundary ``U = exp(-eta d^2)`` for ``d = |P - O| <= d0`` (else 0) and ``F =
    gain 2 eta (P - O) U = -gain grad U`` with the obstacle ``O`` held fixed; outside, the force
    points back inwards with a magnitude that rises as inside up to the peak and holds there
    (``docs/guide/field.md``). ``O`` is where the line through the reference point (the
    geometric centre, :func:`interior_reference`) and ``P`` meets the boundary, nearest ``P``.

    Parameters
    ----------
    boundary_m : array_like, shape (M, 2)
        Boundary vertices [m], device frame, a simple polygon (either orientation).
    eta : float
        eta of Eq 5-6 [1/m^2], > 0.
    d0_m : float
        Range of the field [m], > 0 (default 0.1).
    gain_nm : float
        Gain from ``-grad U`` [1/m] to force [N m] (default 1): the peak force is
        ``gain sqrt(2 eta) e^-1/2`` (17.2 N at eta = 400).
    reference_m : array_like, shape (2,), optional
        The lines' centre; default :func:`interior_reference` of the boundary.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    >>> field = RepulsiveField(square, eta=400.0)
    >>> field.force([[0.3 - field.peak_distance_m, 0.0]]).round(2).tolist()
    [[-17.15, 0.0]]
    """

    def __init__(
        self,
        boundary_m: ArrayLike,
        eta: float,
        d0_m: float = 0.1,
        gain_nm: float = 1.0,
        reference_m: ArrayLike | None = None,
    ) -> None:
        boundary = np.ascontiguousarray(boundary_m, dtype=float)
        if boundary.ndim != 2 or boundary.shape[1] != 2:
            raise InputError(f"boundary_m: expected shape (M, 2), got {boundary.shape}")
        if reference_m is None:
            reference = interior_reference(boundary)
        else:
            reference = np.asarray(reference_m, dtype=float)
        self._core = _core.RepulsiveField(
            boundary,
            np.ascontiguousarray(reference, dtype=float).reshape(-1),
            float(eta),
            float(d0_m),
            float(gain_nm),
        )

    @classmethod
    def from_workspace(
        cls, workspace: Workspace, eta: float, d0_m: float = 0.1, gain_nm: float = 1.0
    ) -> RepulsiveField:
        """The field on a workspace's boundary, centred at its geometric centre (Eq 5-6)."""
        return cls(workspace.boundary_m, eta, d0_m, gain_nm)

    def with_eta(self, eta: float) -> RepulsiveField:
        """The same boundary and settings with another eta (the boundary index is reused)."""
        out = RepulsiveField.__new__(RepulsiveField)
        out._core = self._core.with_params(float(eta), self.d0_m, self.gain_nm)
        return out

    # --- parameters ---------------------------------------------------------------------------
    @property
    def eta(self) -> float:
        """eta [1/m^2]."""
        return float(self._core.eta_per_m2)

    @property
    def d0_m(self) -> float:
        """Range d0 [m]."""
        return float(self._core.d0_m)

    @property
    def gain_nm(self) -> float:
        """Gain [N m]."""
        return float(self._core.gain_nm)

    @property
    def peak_distance_m(self) -> float:
        """Distance of the force peak inside the boundary, ``1/sqrt(2 eta)`` [m]."""
        return float(self._core.peak_distance_m)

    @property
    def boundary_m(self) -> FloatArray:
        """Boundary vertices as the core holds them (counter-clockwise) [m], shape (M, 2)."""
        return np.asarray(self._core.vertices_m)

    @property
    def reference_m(self) -> FloatArray:
        """The reference point the obstacle lines pass through [m], shape (2,)."""
        return np.asarray(self._core.reference_m)

    def __repr__(self) -> str:
        return (
            f"RepulsiveField(eta={self.eta:g}, d0_m={self.d0_m:g}, gain_nm={self.gain_nm:g}, "
            f"vertices={len(self.boundary_m)})"
        )

    # --- queries --------------------------------------------------------------------------------
    def query(self, points_m: ArrayLike) -> FieldQuery:
        """Force, potential, obstacle, distance and inside for each point, shape (N, 2) [m]."""
        p = np.ascontiguousarray(points_m, dtype=float)
        if p.ndim == 1 and p.shape == (2,):
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"points_m: expected shape (N, 2), got {np.shape(points_m)}")
        return FieldQuery(*self._core.query(p))

    def force(self, points_m: ArrayLike) -> FloatArray:
        """Repulsive force [N], shape (N, 2), for points [m] of shape (N, 2) (Eq 7)."""
        return self.query(points_m).force_n

    def potential(self, points_m: ArrayLike) -> FloatArray:
        """Potential U of Eq 5-6, shape (N,) (1 outside the boundary)."""
        return self.query(points_m).potential

    def obstacle(self, points_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Obstacle points O [m], shape (N, 2), and distances |P - O| [m], shape (N,)."""
        q = self.query(points_m)
        return q.obstacle_m, q.distance_m

    def ray_exit(self, angles_rad: ArrayLike) -> FloatArray:
        """Where the ray from the reference point at each angle [rad] first leaves the boundary.

        Shape (N, 2) [m]; on a non-convex boundary, the crossing nearest the reference.
        """
        a = np.ascontiguousarray(np.atleast_1d(np.asarray(angles_rad, dtype=float)).reshape(-1))
        return np.asarray(self._core.ray_exit(a))

    def signed_distance(self, points_m: ArrayLike) -> FloatArray:
        """|P - O| [m], positive inside and negative outside the boundary, shape (N,)."""
        q = self.query(points_m)
        return np.where(q.inside, q.distance_m, -q.distance_m)


# --- force-line curvature (Eq 9-10) -----------------------------------------------------------


class ForceLine(NamedTuple):
    """The force magnitude along one ray of the field, from the boundary inwards."""

    distance_m: FloatArray  #: distance from the boundary [m]
    force_n: FloatArray  #: |F| [N]
    curvature: FloatArray  #: F'' / (1 + F'^2)^(3/2) [1/m], Eq 9
    max_curvature_distance_m: float  #: ^C d of Eq 10 [m]


def force_line(field: RepulsiveField, direction_rad: float = 0.0, samples: int = 4001) -> ForceLine:
    """Sample the force along the ray from the reference point at `direction_rad`, numerically.

    Eq 9 of Miao et al. 2024 (with the exponent 3/2 of the curvature; the printed 2/3 is a
    typo, see the paper notes): the force line is the force magnitude as a function of the
    distance `d` from the boundary, inwards along the ray, for ``0 <= d <= min(d0, depth)``.
    Its derivatives are central differences (``np.gradient``) in SI units (N, m); ``^C d`` is
    where ``|curvature|`` is largest (Eq 10).
    """
    if samples < 101:
        raise InputError(f"samples: expected at least 101, got {samples}")
    u = np.array([np.cos(direction_rad), np.sin(direction_rad)])
    centre = field.reference_m
    edge = field.ray_exit([direction_rad])[0]
    reach = min(field.d0_m, float(np.linalg.norm(edge - centre)))
    d = np.linspace(0.0, reach, samples)
    points = edge[None, :] - d[:, None] * u[None, :]
    q = field.query(points)
    magnitude = np.linalg.norm(q.force_n, axis=1)
    slope = np.gradient(magnitude, d)
    bend = np.gradient(slope, d)
    curvature = bend / (1.0 + slope**2) ** 1.5
    inner = slice(2, samples - 2)  # one-sided differences at the ends are less accurate
    k = 2 + int(np.argmax(np.abs(curvature[inner])))
    return ForceLine(d, magnitude, curvature, float(d[k]))


def max_curvature_distance_m(field: RepulsiveField, rays: int = 8) -> float:
    """^C d of Eq 10 [m]: the distance of the force lines' maximum curvature from the boundary.

    The median over `rays` rays at equal angles (on a straight stretch of boundary all rays give
    the same value; the median discards rays that meet a corner within d0). The closed form of
    the paper notes, ``1/sqrt(2 eta)`` (35.4 mm at eta = 400), is what the tests hold it to.
    """
    angles = np.linspace(0.0, 2.0 * np.pi, rays, endpoint=False)
    return float(np.median([force_line(field, a).max_curvature_distance_m for a in angles]))


# --- the learning of eta (Eq 8, 11) -----------------------------------------------------------


@dataclass(frozen=True)
class EtaDecision:
    """One boundary-tracing round's decision (kept for storage and figures)."""

    round: int  #: 0-based round of the learner
    eta: float  #: eta used during the round [1/m^2]
    target_distance_m: float  #: ^C d at that eta [m] (Eq 10)
    deviation_m: float  #: mean |^C d - d_i| over the round's samples [m] (Eq 11)
    signed_deviation_m: float  #: mean (^C d - d_i) [m]: > 0 when the handle ran nearer the edge
    converged: bool  #: Eq 11 holds: deviation < epsilon
    eta_next: float  #: eta for the next round [1/m^2] (Eq 8)


@dataclass
class EtaLearner:
    """Iterative learning of eta from boundary-tracing rounds (Eq 8 and 11), for one side.

    After each round, the handle's sampled distances to the boundary ``d_i`` are compared with
    the maximum-curvature distance ``^C d(eta)`` (Eq 10): converged when the mean absolute
    deviation is below `epsilon_m` (Eq 11); otherwise ``eta <- eta + rate * d_eta`` (Eq 8).

    ``rule="paper"`` (the default) only grows eta and stops at the first converged round, as the
    paper does (eta0 = 400, d_eta = 30, rate = 0.5, epsilon = 30 mm: +15 per round).
    ``rule="signed"`` grows eta when the handle ran nearer the boundary than ``^C d`` (a larger
    eta moves ``^C d`` outwards) and shrinks it when it ran further in, and keeps learning after
    a converged round. eta stays within ``[eta_min, eta_max]``.

    Distances are signed: a sample outside the boundary counts as a negative distance (it is
    further from ``^C d`` than the same distance inside). ``^C d`` is computed from `field`
    (numerically along its rays) when one is given, else from the closed form
    ``1/sqrt(2 eta)``.

    Examples
    --------
    >>> learner = EtaLearner()
    >>> learner.update(np.full(100, 0.005)).eta_next   # far nearer the edge than 35 mm
    415.0
    """

    eta0: float = 400.0
    d_eta: float = 30.0
    rate: float = 0.5
    epsilon_m: float = 0.030
    rule: Literal["paper", "signed"] = "paper"
    eta_min: float = 50.0
    eta_max: float = 5000.0
    field: RepulsiveField | None = None
    history_: list[EtaDecision] = dataclass_field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        checks = [
            (
                "eta0",
                self.eta0,
                self.eta_min <= self.eta0 <= self.eta_max,
                f"eta_min <= eta0 <= eta_max ({self.eta_min:g}..{self.eta_max:g} 1/m^2)",
            ),
            ("d_eta", self.d_eta, self.d_eta > 0, "> 0 [1/m^2]"),
            ("rate", self.rate, 0 < self.rate <= 1, "0 < rate <= 1"),
            ("epsilon_m", self.epsilon_m, 0 < self.epsilon_m < 1, "0 < epsilon_m < 1 [m]"),
            ("eta_min", self.eta_min, 0 < self.eta_min < self.eta_max, "0 < eta_min < eta_max"),
        ]
        for name, value, ok, expected in checks:
            if not (np.isfinite(value) and ok):
                raise InputError(f"{name} = {value!r}: expected {expected}")
        if self.rule not in ("paper", "signed"):
            raise InputError(f"rule = {self.rule!r}: expected 'paper' or 'signed'")

    @property
    def eta_(self) -> float:
        """The eta to use in the next round [1/m^2]."""
        return self.history_[-1].eta_next if self.history_ else self.eta0

    @property
    def converged_(self) -> bool:
        """Whether the paper's rule has stopped (a round met Eq 11)."""
        return any(d.converged for d in self.history_)

    def target_distance_m(self, eta: float) -> float:
        """^C d at `eta` [m] (Eq 10): along the field's rays, or ``1/sqrt(2 eta)`` without one."""
        if self.field is None:
            return float(1.0 / np.sqrt(2.0 * eta))
        return max_curvature_distance_m(self.field.with_eta(eta))

    def update(self, distances_m: ArrayLike) -> EtaDecision:
        """Take one boundary-tracing round's sampled distances [m] (signed); decide (Eq 8, 11).

        A round with no samples or with a non-finite distance is refused (the learner is left
        as it was).
        """
        d = np.asarray(distances_m, dtype=float).reshape(-1)
        if d.size == 0:
            raise InputError("distances_m: the round has no samples")
        bad = np.flatnonzero(~np.isfinite(d))
        if bad.size:
            raise InputError(f"distances_m: sample {int(bad[0])} is not finite ({d[bad[0]]})")
        eta = self.eta_
        target = self.target_distance_m(eta)
        signed = float(np.mean(target - d))
        deviation = float(np.mean(np.abs(target - d)))
        converged = deviation < self.epsilon_m
        step = self.rate * self.d_eta
        if self.rule == "paper":
            eta_next = eta if (converged or self.converged_) else eta + step
        else:
            eta_next = eta if converged else eta + step * np.sign(signed)
        eta_next = float(np.clip(eta_next, self.eta_min, self.eta_max))
        decision = EtaDecision(
            round=len(self.history_),
            eta=eta,
            target_distance_m=target,
            deviation_m=deviation,
            signed_deviation_m=signed,
            converged=converged,
            eta_next=eta_next,
        )
        self.history_.append(decision)
        return decision

"""Standard Denavit-Hartenberg chains, batched over joint configurations (Eq 3-4).

Each link is ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i +
offset_i`` (Eq 4 of Miao et al. 2024), and the chain is ``base @ A_1 ... A_n @ tool`` (Eq 3).
All joints are revolute; lengths in metres, angles in radians.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehabarm.errors import InputError

__all__ = ["DHChain"]

FloatArray = NDArray[np.float64]
_FK_CHUNK = 8192


def _vector(name: str, values: ArrayLike, n: int | None) -> FloatArray:
    arr = np.array(values, dtype=float).reshape(-1)
    if n is not None and arr.shape != (n,):
        raise InputError(f"{name}: expected {n} values (one per joint), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _transform(name: str, value: ArrayLike | None) -> FloatArray:
    if value is None:
        t = np.eye(4)
    else:
        t = np.array(value, dtype=float)
        if t.shape != (4, 4):
            raise InputError(f"{name}: expected a 4x4 homogeneous transform, got shape {t.shape}")
        r = t[:3, :3]
        if (
            not np.all(np.isfinite(t))
            or not np.allclose(r.T @ r, np.eye(3), atol=1e-9)
            or not np.isclose(np.linalg.det(r), 1.0, atol=1e-9)
            or not np.allclose(t[3], [0, 0, 0, 1])
        ):
            raise InputError(f"{name}: expected an element of SE(3) (rotation, translation)")
    t.setflags(write=False)
    return t


class DHChain:
    """A serial chain of revolute joints in standard DH convention (Eq 3-4).

    Parameters
    ----------
    alpha, a, d, offset : sequence of float, one value per joint
        Link twist [rad], link length [m], link offset [m] and joint-angle offset [rad].
    qlim : array_like of shape (n, 2), optional
        Joint limits [rad], ``[min, max]`` per joint.
    base, tool : (4, 4) array_like, optional
        Fixed transforms before the first and after the last link (identity by default).

    Examples
    --------
    >>> import numpy as np
    >>> planar = DHChain(alpha=[0, 0], a=[0.3, 0.25], d=[0, 0], offset=[0, 0])
    >>> planar.positions(np.array([[0.0, np.pi / 2]])).round(3).tolist()
    [[0.3, 0.25, 0.0]]
    """

    def __init__(
        self,
        alpha: Sequence[float] | ArrayLike,
        a: Sequence[float] | ArrayLike,
        d: Sequence[float] | ArrayLike,
        offset: Sequence[float] | ArrayLike,
        qlim: ArrayLike | None = None,
        *,
        base: ArrayLike | None = None,
        tool: ArrayLike | None = None,
    ) -> None:
        self.alpha = _vector("alpha", alpha, None)
        n = self.alpha.size
        if n == 0:
            raise InputError("alpha: expected at least one joint")
        self.a = _vector("a", a, n)
        self.d = _vector("d", d, n)
        self.offset = _vector("offset", offset, n)
        if qlim is None:
            self.qlim: FloatArray | None = None
        else:
            lim = np.array(qlim, dtype=float)
            if lim.shape != (n, 2):
                raise InputError(f"qlim: expected shape ({n}, 2), got {lim.shape}")
            if not np.all(np.isfinite(lim)) or np.any(lim[:, 0] > lim[:, 1]):
                raise InputError("qlim: expected finite [min, max] rows with min <= max")
            lim.setflags(write=False)
            self.qlim = lim
        self.base = _transform("base", base)
        self.tool = _transform("tool", tool)
        self._ca, self._sa = np.cos(self.alpha), np.sin(self.alpha)
        # Tz(d) Tx(a) Rx(alpha) of each link: the constant part of Eq 4
        const = np.zeros((n, 4, 4))
        const[:, 0, 0] = 1.0
        const[:, 0, 3] = self.a
        const[:, 1, 1], const[:, 1, 2] = self._ca, -self._sa
        const[:, 2, 1], const[:, 2, 2] = self._sa, self._ca
        const[:, 2, 3] = self.d
        const[:, 3, 3] = 1.0
        self._const = const

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.alpha.size)

    def __repr__(self) -> str:
        return f"DHChain(n_joints={self.n_joints})"

    def _check_q(self, q: ArrayLike) -> tuple[FloatArray, bool]:
        arr = np.asarray(q, dtype=float)
        single = arr.ndim == 1
        arr = np.atleast_2d(arr)
        if arr.ndim != 2 or arr.shape[1] != self.n_joints:
            raise InputError(
                f"q: expected shape (N, {self.n_joints}) or ({self.n_joints},), got {np.shape(q)}"
            )
        if not np.all(np.isfinite(arr)):
            raise InputError("q: expected finite joint angles (found NaN or infinity)")
        return arr, single

    def forward(self, q: ArrayLike) -> FloatArray:
        """Forward kinematics ``base A_1 ... A_n tool`` (Eq 3).

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (N, 4, 4) (or (4, 4) for a single configuration)
            Homogeneous transforms of the tool frame in the base's parent frame.
        """
        arr, single = self._check_q(q)
        out = np.zeros((arr.shape[0], 4, 4))
        out[:, 3, 3] = 1.0
        for start in range(0, arr.shape[0], _FK_CHUNK):  # chunks stay in cache
            block = arr[start : start + _FK_CHUNK] + self.offset
            # the top three rows of base A_1 ... A_i; each link is Rz(theta) (the only part that
            # varies: a rotation of two columns) times a constant matrix (one BLAS product)
            m = np.repeat(self.base[None, :3, :], len(block), axis=0)
            for i in range(self.n_joints):
                ct, st = np.cos(block[:, i])[:, None], np.sin(block[:, i])[:, None]
                c0, c1 = m[:, :, 0].copy(), m[:, :, 1]
                m[:, :, 0] = c0 * ct + c1 * st
                m[:, :, 1] = c1 * ct - c0 * st
                m = (m.reshape(-1, 4) @ self._const[i]).reshape(-1, 3, 4)
            out[start : start + len(block), :3, :] = (m.reshape(-1, 4) @ self.tool).reshape(
                -1, 3, 4
            )
        return out[0] if single else out

    def positions(self, q: ArrayLike) -> FloatArray:
        """Tool-frame origin for each configuration, shape (N, 3) (or (3,)) [m].

        Equal to ``forward(q)[..., :3, 3]``, computed by carrying one point back through the
        links instead of multiplying full transforms (about 4 times fewer operations).
        """
        arr, single = self._check_q(q)
        p = self.point_before_joint(arr, 0)
        out = p @ self.base[:3, :3].T + self.base[:3, 3]
        return out[0] if single else out

    def point_before_joint(self, q: ArrayLike, first: int) -> FloatArray:
        """Tool origin expressed in frame ``first``, shape (N, 3) [m].

        `q` holds the angles of joints ``first + 1 .. n`` (shape (N, n - first)); the result is
        ``A_{first+1} ... A_n tool`` applied to the origin, so ``first = 0`` gives the point in
        the base frame before `base` is applied.
        """
        arr = np.atleast_2d(np.asarray(q, dtype=float))
        if not 0 <= first < self.n_joints or arr.shape[1] != self.n_joints - first:
            raise InputError(
                f"q: expected {self.n_joints - first} joint angles after joint {first}, "
                f"got shape {arr.shape}"
            )
        tool = self.tool[:3, 3]
        p = tuple(np.full(arr.shape[0], c) for c in tool)
        for i in range(self.n_joints - 1, first - 1, -1):
            p = self._apply_link(p, i, arr[:, i - first] + self.offset[i])
        return np.stack(p, axis=-1)

    def first_joint_lever(self, q: ArrayLike) -> FloatArray:
        """The tool origin just before joint 1 turns it, shape (N, 3) [m].

        With `q` the angles of joints 2..n (shape (N, n - 1)), this is ``Tz(d1) Tx(a1)
        Rx(alpha1) A_2 ... A_n tool`` applied to the origin, so that the tool origin in the base
        frame is ``Rz(q1 + offset1) @ lever``: a workspace section solves ``q1`` from it in
        closed form.
        """
        p = self.point_before_joint(q, 1)
        return np.stack(self._apply_link((p[:, 0], p[:, 1], p[:, 2]), 0, None), axis=-1)

    def _apply_link(
        self, p: tuple[FloatArray, ...], i: int, theta: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``Rz(theta) Tz(d_i) Tx(a_i) Rx(alpha_i) p`` on points given as (x, y, z) arrays."""
        x, y, z = p
        ca, sa = self._ca[i], self._sa[i]
        if abs(ca) < 1e-15:  # alpha = +/- 90 deg: skip the products with cos(alpha) ~ 6e-17
            y, z = -sa * z, sa * y
        elif ca != 1.0 or sa != 0.0:
            y, z = ca * y - sa * z, sa * y + ca * z
        if self.a[i] != 0.0:
            x = x + self.a[i]
        if self.d[i] != 0.0:
            z = z + self.d[i]
        if theta is not None:
            ct, st = np.cos(theta), np.sin(theta)
            x, y = ct * x - st * y, st * x + ct * y
        return x, y, z

    def within_limits(self, q: ArrayLike) -> NDArray[np.bool_]:
        """True for each configuration inside `qlim` (all True without limits), shape (N,)."""
        arr, _ = self._check_q(q)
        if self.qlim is None:
            ok = np.ones(arr.shape[0], dtype=bool)
        else:
            ok = np.all((arr >= self.qlim[:, 0]) & (arr <= self.qlim[:, 1]), axis=1)
        return ok

"""TOPSIS (Hwang and Yoon 1981), the ranking of Eq 26 of Miao et al. 2024: closeness of each
alternative to the ideal solution, with vector normalisation (pymcdm's, passed explicitly in the
tests: its default is min-max)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehabarm.errors import InputError

__all__ = ["topsis"]

FloatArray = NDArray[np.float64]


def topsis(matrix: ArrayLike, weights: ArrayLike, benefit: ArrayLike) -> FloatArray:
    """Closeness of each alternative to the ideal solution by classical TOPSIS (Hwang & Yoon 1981).

    Vector normalisation of each criterion (column), weighted; the ideal solution takes each
    criterion's best value (largest for a benefit, smallest for a cost), the anti-ideal its
    worst; closeness ``D- / (D+ + D-)``, higher is better. A criterion whose column is all
    zero cannot tell alternatives apart and counts for nothing; an alternative that is both the
    ideal and the anti-ideal (all alternatives equal) has closeness 1.

    Parameters
    ----------
    matrix : (alternatives, criteria) array, finite
    weights : (criteria,) array, finite, non-negative, with a positive sum (normalised to 1)
    benefit : (criteria,) bool array, True where larger is better

    Examples
    --------
    >>> topsis([[1, 2], [2, 1], [3, 3]], [0.5, 0.5], [True, False]).round(3).tolist()
    [0.447, 0.577, 0.5]
    """
    m = np.asarray(matrix, dtype=float)
    w = np.asarray(weights, dtype=float).reshape(-1)
    b = np.asarray(benefit, dtype=bool).reshape(-1)
    if m.ndim != 2 or m.shape[0] < 1:
        raise InputError(f"matrix: expected shape (alternatives, criteria), got {m.shape}")
    if w.shape != (m.shape[1],) or b.shape != (m.shape[1],):
        raise InputError(
            f"weights and benefit: expected {m.shape[1]} values each, got {w.size} and {b.size}"
        )
    if not np.isfinite(m).all():
        raise InputError("matrix: expected finite values (found NaN or infinity)")
    if not np.isfinite(w).all() or (w < 0).any() or not w.sum() > 0:
        raise InputError(f"weights = {w.tolist()}: expected finite values >= 0 with a sum > 0")
    norm = np.sqrt(np.sum(m**2, axis=0))
    r = np.divide(m, norm, out=np.zeros_like(m), where=norm > 0)
    v = r * (w / w.sum())
    ideal = np.where(b, v.max(axis=0), v.min(axis=0))
    anti = np.where(b, v.min(axis=0), v.max(axis=0))
    d_plus = np.sqrt(np.sum((v - ideal) ** 2, axis=1))
    d_minus = np.sqrt(np.sum((v - anti) ** 2, axis=1))
    total = d_plus + d_minus
    closeness: FloatArray = np.divide(d_minus, total, out=np.ones_like(total), where=total > 0)
    return closeness

"""Figures in the manner of the paper's (matplotlib, headless-safe).

Functions draw on a given ``Axes`` (or make one) and return it; they never call ``show``.
Positions are drawn in millimetres in the device frame, seen from above with the subject at the
bottom of the figure (y, towards the subject, points down the page).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rehabarm.workspace import Workspace

__all__ = ["PAPER_TARGETS_MM", "plot_workspaces", "save"]

#: The paper's reaching targets (Miao et al. 2024, section 3.1), device frame [mm].
PAPER_TARGETS_MM: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "left": ((-400.0, 200.0), (-230.0, 50.0)),
    "right": ((400.0, 200.0), (230.0, 50.0)),
}

_COLOURS = {"left": "tab:blue", "right": "tab:orange"}


def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=(10, 4.8), layout="constrained")
    return fig.add_subplot()


def plot_workspaces(
    workspaces: Mapping[str, Workspace] | Sequence[Mapping[str, Workspace]],
    *,
    targets_mm: Mapping[str, Sequence[Sequence[float]]] | None = None,
    labels: Sequence[str] | None = None,
    ax: Axes | None = None,
    title: str | None = "Subject-specific workspaces at the handle height",
) -> Axes:
    """Both handles' workspaces, their geometric centres and the targets (like Figure 3).

    Parameters
    ----------
    workspaces : mapping side -> Workspace, or a sequence of them (one per subject)
    targets_mm : mapping side -> targets [mm], optional
        Defaults to the paper's targets; pass ``{}`` for none.
    labels : sequence of str, optional
        One label per subject (for several subjects).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    sets = [workspaces] if isinstance(workspaces, Mapping) else list(workspaces)
    styles = ["-", "--", ":", "-."]
    for i, by_side in enumerate(sets):
        name = labels[i] if labels else None
        for side, ws in by_side.items():
            ring = np.vstack([ws.boundary_mm, ws.boundary_mm[:1]])
            style: dict[str, Any] = {"color": _COLOURS.get(side, "k"), "ls": styles[i % 4]}
            label = f"{side} ({name})" if name else side
            ax.plot(ring[:, 0], ring[:, 1], lw=1.5, label=label, **style)
            if i == 0:
                ax.fill(ring[:, 0], ring[:, 1], alpha=0.08, color=style["color"])
            c = ws.centroid_mm
            ax.plot(c[0], c[1], marker="+", ms=10, mew=2, color=style["color"])
    targets = PAPER_TARGETS_MM if targets_mm is None else targets_mm
    first = True
    for pts in targets.values():
        for x, y in pts:
            ax.plot(x, y, "o", ms=7, mfc="none", mec="crimson", label="targets" if first else None)
            first = False
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("x [mm] (device frame, to the subject's right)")
    ax.set_ylabel("y [mm] (towards the subject)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return ax


def save(ax: Axes, path: Any, dpi: int = 150) -> None:
    """Save the figure holding `ax` (PNG, SVG or PDF by the file's extension)."""
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    fig.savefig(path, dpi=dpi)

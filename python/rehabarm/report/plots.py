"""Figures in the manner of the paper's (matplotlib, headless-safe).

Functions draw on a given ``Axes`` (or make one) and return it; they never call ``show``.
Positions are drawn in millimetres in the device frame, seen from above with the subject at the
bottom of the figure (y, towards the subject, points down the page).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rehabarm.errors import InputError
from rehabarm.model.workspace import Workspace
from rehabarm.session.protocol import PAPER_TARGETS_MM

__all__ = [
    "FIGURE_FORMATS",
    "figure_path",
    "plot_eta_history",
    "plot_field",
    "plot_workspaces",
    "save",
]

#: The figure formats rehabarm writes, by file extension: matplotlib's Agg, SVG and PDF
#: backends, which need nothing outside matplotlib (its PGF needs LaTeX, AVIF a Pillow built
#: with it).
FIGURE_FORMATS = ("png", "svg", "pdf")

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
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncols=5, fontsize="small")
    if title:
        ax.set_title(title)
    return ax


def figure_path(path: str | Path, option: str = "figure") -> Path:
    """`path` as a figure file: an extension of FIGURE_FORMATS (any case), in a directory that
    exists. Checked before a figure is computed, so a typo costs nothing; `option` names the
    path in the message (``"--plot"``)."""
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in FIGURE_FORMATS:
        got = f"format {suffix!r}" if suffix else "no extension"
        raise InputError(
            f"{option} {path}: {got}: expected a file name ending in "
            f"{', '.join('.' + f for f in FIGURE_FORMATS[:-1])} or .{FIGURE_FORMATS[-1]}"
        )
    if not path.parent.is_dir():
        raise InputError(
            f"{option} {path}: directory {str(path.parent)!r} does not exist: expected the "
            "figure in an existing directory"
        )
    return path


def save(figure: Axes | Figure, path: str | Path, dpi: int = 150) -> None:
    """Save a figure, or the figure holding an Axes (PNG, SVG or PDF by the file's extension,
    checked by :func:`figure_path`)."""
    fig = figure if isinstance(figure, Figure) else figure.get_figure()
    assert isinstance(fig, Figure)
    fig.savefig(figure_path(path), dpi=dpi)


def plot_field(
    field: Any,
    *,
    workspace: Workspace | None = None,
    etas: Sequence[float] = (400.0, 530.0, 560.0),
    title: str | None = None,
) -> Figure:
    """The repulsive field like the paper's Figure 4: the field and its force lines.

    Left: the potential U over the workspace (the field's surface, seen from above), the
    boundary, force arrows and the line of maximum curvature (``^C d`` inside the boundary along
    each ray, Eq 10). Right: force lines (force magnitude against distance from the boundary
    along a ray, Eq 9) for several eta, each with its maximum-curvature point.
    """
    from rehabarm.field.repulsive import force_line

    fig = Figure(figsize=(12, 4.8), layout="constrained")
    ax, lines = fig.subplots(1, 2, width_ratios=[1.4, 1.0])
    ring = np.vstack([field.boundary_m, field.boundary_m[:1]]) * 1e3
    lo, hi = ring.min(axis=0) - 20.0, ring.max(axis=0) + 20.0
    xs = np.linspace(lo[0], hi[0], 240)
    ys = np.linspace(lo[1], hi[1], 160)
    gx, gy = np.meshgrid(xs, ys)
    q = field.query(np.column_stack([gx.ravel(), gy.ravel()]) * 1e-3)
    u = np.where(q.inside, q.potential, np.nan).reshape(gx.shape)
    image = ax.pcolormesh(gx, gy, u, cmap="viridis", shading="auto", vmin=0.0, vmax=1.0)
    fig.colorbar(image, ax=ax, label="U (Eq 5-6)", shrink=0.8)
    ax.plot(ring[:, 0], ring[:, 1], "k-", lw=1.2, label="boundary")
    step = 8
    sub = (slice(None, None, step), slice(None, None, step))
    fx = q.force_n[:, 0].reshape(gx.shape)[sub]
    fy = q.force_n[:, 1].reshape(gy.shape)[sub]
    ax.quiver(gx[sub], gy[sub], fx, fy, color="black", alpha=0.7, width=0.002, scale=400.0)
    angles = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
    direction = np.column_stack([np.cos(angles), np.sin(angles)])
    centre = field.reference_m
    curve = (field.ray_exit(angles) - field.peak_distance_m * direction) * 1e3
    ax.plot(
        curve[:, 0],
        curve[:, 1],
        "--",
        color="orange",
        lw=1.0,
        label=f"max. curvature, {field.peak_distance_m * 1e3:.1f} mm in",
    )
    ax.plot(*(centre * 1e3), "k+", ms=10, mew=2, label="reference (centre)")
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm] (towards the subject)")
    ax.legend(loc="lower left", fontsize="x-small")
    ax.set_title(title or f"Repulsive field, eta = {field.eta:g} 1/m^2")
    for eta in etas:
        line = force_line(field.with_eta(eta))
        lines.plot(line.distance_m * 1e3, line.force_n, label=f"eta = {eta:g}")
        k = int(np.argmin(np.abs(line.distance_m - line.max_curvature_distance_m)))
        lines.plot(line.distance_m[k] * 1e3, line.force_n[k], "ko", ms=4)
    lines.set_xlabel("distance from the boundary along a ray [mm]")
    lines.set_ylabel("|F_rep| [N]")
    lines.set_title("Force lines, maximum curvature (Eq 9-10)")
    lines.grid(alpha=0.3)
    lines.legend(fontsize="small")
    if workspace is not None:
        ax.plot(*workspace.centroid_mm, "x", color="crimson", ms=8)
    return fig


def plot_eta_history(histories: Mapping[str, Sequence[Any]], epsilon_m: float = 0.03) -> Figure:
    """Deviation per round and eta per round, per side, like the paper's Figure 7.

    `histories` maps a side to its :class:`~rehabarm.field.learning.EtaDecision` list.
    """
    fig = Figure(figsize=(10, 3.8 * max(1, len(histories))), layout="constrained")
    axes = fig.subplots(max(1, len(histories)), 1, squeeze=False)[:, 0]
    for ax, (side, history) in zip(axes, histories.items(), strict=False):
        rounds = np.arange(1, len(history) + 1)
        deviation = np.array([d.deviation_m for d in history]) * 1e3
        eta = np.array([d.eta for d in history])
        colours = ["tab:green" if d.converged else "tab:blue" for d in history]
        ax.bar(rounds, deviation, color=colours, label="deviation (Eq 11)")
        ax.axhline(epsilon_m * 1e3, color="k", ls="--", lw=1, label="epsilon")
        ax.set_ylabel("mean deviation [mm]")
        ax.set_xlabel("boundary-tracing round")
        twin = ax.twinx()
        twin.plot(rounds, eta, "o-", color="gray", label="eta")
        twin.set_ylabel("eta [1/m^2]")
        ax.set_title(f"{side}: eta {eta[0]:g} -> {history[-1].eta_next:g}")
        ax.legend(loc="upper right", fontsize="small")
    return fig

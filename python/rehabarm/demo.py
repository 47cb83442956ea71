"""``rehabarm demo``: the main job on the embedded defaults.

At this stage of the project: the workspaces of the paper's two healthy subjects (1750 and
1780 mm, the paper's 1765 +- 21 mm) on the default setup, saved as JSON, drawn as in Figure 3,
and summarised. Later stages extend it to both experiments on the simulated robot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from rehabarm.plots import PAPER_TARGETS_MM, plot_workspaces, save
from rehabarm.setup import Setup
from rehabarm.subject import SIDES, Subject
from rehabarm.workspace import Workspace, build_workspace, save_workspaces

__all__ = ["DEMO_HEIGHTS_MM", "run_demo"]

DEMO_HEIGHTS_MM = (1750.0, 1780.0)


def _summary(height_mm: float, spaces: dict[str, Workspace]) -> dict[str, Any]:
    sides = {}
    for side, ws in spaces.items():
        targets = np.asarray(PAPER_TARGETS_MM[side]) * 1e-3
        sides[side] = {
            "area_mm2": round(ws.area_mm2, 1),
            "centroid_mm": [round(v, 2) for v in ws.centroid_mm],
            "vertices": len(ws.boundary_m),
            "targets_inside": bool(ws.contains(targets).all()),
        }
    return {"height_mm": height_mm, "workspace": sides}


def run_demo(
    out: Path, *, seed: int = 0, samples: int = 1_000_000, progress: bool = True
) -> dict[str, Any]:
    """Build, save, draw and summarise the demo subjects' workspaces into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    setup = Setup()
    console = Console(stderr=True, quiet=not progress)
    all_spaces: list[dict[str, Workspace]] = []
    subjects = []
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("workspaces", total=len(DEMO_HEIGHTS_MM) * len(SIDES))
        for height in DEMO_HEIGHTS_MM:
            subject = Subject(height_mm=height)
            spaces: dict[str, Workspace] = {}
            for side in SIDES:
                spaces[side] = build_workspace(subject, setup, side, samples=samples, seed=seed)
                bar.advance(task)
            save_workspaces(spaces, out / f"workspace_{height:.0f}mm.json")
            all_spaces.append(spaces)
            subjects.append(_summary(height, spaces))
    figure = out / "workspaces.png"
    save(plot_workspaces(all_spaces, labels=[f"{h:.0f} mm" for h in DEMO_HEIGHTS_MM]), figure)

    table = Table(title="Workspaces at the handle height (device frame)")
    for column in ("subject", "side", "area (cm²)", "centre (mm)", "targets inside"):
        table.add_column(column)
    for s in subjects:
        for side, w in s["workspace"].items():
            cx, cy = w["centroid_mm"]
            table.add_row(
                f"{s['height_mm']:.0f} mm",
                side,
                f"{w['area_mm2'] / 100:.0f}",
                f"[{cx:.0f}, {cy:.0f}]",
                "yes" if w["targets_inside"] else "NO",
            )
    console.print(table)
    console.print(f"figure: {figure}\nworkspaces: {out}/workspace_*.json")
    return {"subjects": subjects, "figure": str(figure), "seed": seed, "samples": samples}

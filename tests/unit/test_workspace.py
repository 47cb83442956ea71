"""Workspaces: convergence, symmetry, the paper's targets, monotonicity, files, bad input."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from shapely.affinity import scale

from rehabarm import (
    InputError,
    Setup,
    Subject,
    Workspace,
    WorkspaceError,
    arm_model,
    build_workspace,
    load_workspaces,
    save_workspaces,
)
from rehabarm.model.workspace import section_points
from rehabarm.session.protocol import PAPER_TARGETS_MM

N = 200_000  # enough for 0.2 % of the area (see the convergence test)


@cache
def ws(height_mm: float, side: str, samples: int = N, seed: int = 0, rom: str = "") -> Workspace:
    data: dict = {"height_mm": height_mm}
    if rom == "reduced-shoulder":
        data["rom"] = {
            s: {"shoulder_flexion_deg": [-10, 25], "shoulder_abduction_deg": [0, 20]}
            for s in ("left", "right")
        }
    return build_workspace(Subject.from_mapping(data), Setup(), side, samples=samples, seed=seed)


@pytest.mark.slow
@pytest.mark.parametrize("side", ["left", "right"])
def test_area_converges_between_2e5_and_1e6_samples(side: str) -> None:
    small, large = ws(1765.0, side, 200_000), ws(1765.0, side, 1_000_000)
    assert abs(small.area_m2 - large.area_m2) / large.area_m2 < 0.01
    assert small.polygon.symmetric_difference(large.polygon).area / large.area_m2 < 0.01


@pytest.mark.parametrize("height_mm", [1750.0, 1780.0])
def test_left_and_right_are_mirror_images(height_mm: float) -> None:
    left, right = ws(height_mm, "left"), ws(height_mm, "right")  # independent sample streams
    mirrored = scale(left.polygon, xfact=-1.0, yfact=1.0, origin=(0, 0))
    assert mirrored.symmetric_difference(right.polygon).area < 0.01 * right.area_m2
    assert left.centroid_m[0] == pytest.approx(-right.centroid_m[0], abs=2e-3)


@pytest.mark.parametrize("height_mm", [1750.0, 1780.0])
@pytest.mark.parametrize("side", ["left", "right"])
def test_paper_targets_lie_inside(height_mm: float, side: str) -> None:
    targets = np.asarray(PAPER_TARGETS_MM[side]) * 1e-3
    space = ws(height_mm, side)
    assert space.contains(targets).all()
    # with a margin: the field works within d0 of the boundary, the targets are well clear
    assert shapely.distance(space.polygon.exterior, shapely.points(targets)).min() > 0.05


def test_taller_subject_has_a_larger_workspace() -> None:
    for side in ("left", "right"):
        areas = [ws(h, side).area_m2 for h in (1600.0, 1750.0, 1780.0, 1900.0)]
        assert areas == sorted(areas)
        assert areas[0] < areas[-1] * 0.95


def test_reduced_shoulder_range_gives_a_smaller_workspace_inside_the_healthy_one() -> None:
    for side in ("left", "right"):
        healthy, reduced = ws(1765.0, side), ws(1765.0, side, rom="reduced-shoulder")
        assert reduced.area_m2 < 0.95 * healthy.area_m2
        outside = reduced.polygon.difference(healthy.polygon).area
        assert outside < 0.002 * reduced.area_m2  # inside up to the sampling of the edge


def test_boundary_is_conservative_and_within_two_cells_of_the_reach() -> None:
    """Oracle: for each boundary vertex, search the joint space for a grip near it (scipy)."""
    subject, setup = Subject(height_mm=1765), Setup()
    space = ws(1765.0, "left")
    arm = arm_model(subject, setup, "left")
    qlim = arm.chain.qlim
    assert qlim is not None
    lo, hi = qlim[1:, 0], qlim[1:, 1]
    rng = np.random.default_rng(42)
    q_rest = rng.uniform(lo, hi, (200_000, 6))
    points, rows = section_points(arm, setup.plane_z_m, q_rest)
    travel = setup.travel_m("left")
    in_travel = np.all((points >= travel[:2, 0]) & (points <= travel[:2, 1]), axis=1)
    # samples lie inside, but for those within the one-cell conservative margin
    assert space.contains(points[in_travel]).mean() > 0.98
    tree = cKDTree(points)
    on_travel_edge = np.any(
        np.isclose(space.boundary_m[:, None, :], travel[:2].T, atol=1e-9), axis=(1, 2)
    )

    def gap(q: np.ndarray, target: np.ndarray) -> float:
        xy, _ = section_points(arm, setup.plane_z_m, np.clip(q, lo, hi)[None, :])
        return float(np.min(np.linalg.norm(xy - target, axis=1))) if len(xy) else 1.0

    worst = 0.0
    for vertex in space.boundary_m[~on_travel_edge][::3]:
        _, nearest = tree.query(vertex, k=8)
        best = min(
            minimize(
                gap,
                q_rest[rows[i]],
                args=(vertex,),
                method="Nelder-Mead",
                options={"xatol": 1e-5, "fatol": 1e-6, "maxiter": 400},
            ).fun
            for i in nearest
        )
        worst = max(worst, best)
    assert worst < 2 * space.resolution_m


def test_exact_section_agrees_with_a_plain_slab_of_forward_kinematics() -> None:
    """Oracle: plain FK of all 7 joints, cut to a thin slab at the handle plane."""
    subject, setup = Subject(height_mm=1765), Setup()
    arm = arm_model(subject, setup, "left")
    qlim = arm.chain.qlim
    assert qlim is not None
    q = np.random.default_rng(7).uniform(qlim[:, 0], qlim[:, 1], (2_000_000, 7))
    p = arm.chain.positions(q)
    slab = p[np.abs(p[:, 2] - setup.plane_z_m) < 0.005, :2]
    travel = setup.travel_m("left")
    slab = slab[np.all((slab >= travel[:2, 0]) & (slab <= travel[:2, 1]), axis=1)]
    assert len(slab) > 1000
    space = ws(1765.0, "left")
    # every slab point is reachable, so within a cell (plus the slab's tilt) of the workspace
    near = space.polygon.buffer(2 * space.resolution_m)
    assert shapely.contains_xy(near, slab[:, 0], slab[:, 1]).mean() > 0.999


def test_section_points_lie_exactly_on_the_plane() -> None:
    subject, setup = Subject(height_mm=1765), Setup(handle_height_mm=180)
    arm = arm_model(subject, setup, "right")
    qlim = arm.chain.qlim
    assert qlim is not None
    q_rest = np.random.default_rng(3).uniform(qlim[1:, 0], qlim[1:, 1], (20_000, 6))
    xy, rows = section_points(arm, setup.plane_z_m, q_rest)
    assert len(xy) > 1000
    # rebuild the full configurations: solve nothing, just check FK lands on the plane
    lever = arm.chain.first_joint_lever(q_rest[rows])
    assert lever.shape == (len(xy), 3)
    z_plane = setup.plane_z_m
    # find q1 back from the xy by brute force on a fine grid would be slow; instead use the
    # closed form's defining property through full FK with q1 recovered by atan2
    base = arm.chain.base
    u = (np.column_stack([xy, np.full(len(xy), z_plane)]) - base[:3, 3]) @ base[:3, :3]
    theta = np.arctan2(u[:, 1], u[:, 0]) - np.arctan2(lever[:, 1], lever[:, 0])
    q = np.column_stack([theta - arm.chain.offset[0], q_rest[rows]])
    full = arm.chain.positions(q)
    np.testing.assert_allclose(full[:, 2], z_plane, atol=1e-12)
    np.testing.assert_allclose(full[:, :2], xy, atol=1e-12)
    q1 = np.mod(q[:, 0] - qlim[0, 0], 2 * np.pi) + qlim[0, 0]
    assert np.all((q1 >= qlim[0, 0] - 1e-12) & (q1 <= qlim[0, 1] + 1e-12))


def test_same_seed_same_workspace_other_seed_close() -> None:
    a = build_workspace(Subject(height_mm=1765), Setup(), "left", samples=20_000, seed=3)
    b = build_workspace(Subject(height_mm=1765), Setup(), "left", samples=20_000, seed=3)
    np.testing.assert_array_equal(a.boundary_m, b.boundary_m)
    c, d = ws(1765.0, "left", seed=0), ws(1765.0, "left", seed=1)
    assert not np.array_equal(c.boundary_m, d.boundary_m)
    assert c.area_m2 == pytest.approx(d.area_m2, rel=0.005)


def test_geometry_properties() -> None:
    space = ws(1765.0, "left")
    assert space.frame == "device"
    assert space.boundary_m.shape[1] == 2
    assert not space.boundary_m.flags.writeable
    assert shapely.Polygon(space.boundary_m).exterior.is_ccw
    np.testing.assert_allclose(space.boundary_mm, space.boundary_m * 1e3)
    assert space.area_mm2 == pytest.approx(space.area_m2 * 1e6)
    assert space.contains(space.centroid_m)
    assert space.contains(np.zeros((0, 2))).shape == (0,)


def test_contains_checks_its_input() -> None:
    space = ws(1765.0, "left")
    with pytest.raises(InputError, match=r"shape \(N, 2\)"):
        space.contains(np.zeros((3, 3)))
    with pytest.raises(InputError, match="finite"):
        space.contains([[np.nan, 0.0]])


def test_json_round_trip(tmp_path: Path) -> None:
    spaces = {"left": ws(1765.0, "left"), "right": ws(1765.0, "right")}
    path = tmp_path / "ws.json"
    save_workspaces(spaces, path)
    doc = json.loads(path.read_text())
    assert doc["frame"] == "device"
    assert set(doc["left"]) >= {"boundary_mm", "centroid_mm", "area_mm2"}
    back = load_workspaces(path)
    for side, space in spaces.items():
        np.testing.assert_allclose(back[side].boundary_m, space.boundary_m, atol=1e-15)
        assert back[side].area_m2 == pytest.approx(space.area_m2, rel=1e-12)
        assert back[side].samples == space.samples


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("not json", "not a workspace JSON document"),
        ('{"left": {}}', '"frame": "device"'),
        ('{"frame": "device"}', "expected a 'left' or 'right' workspace"),
        ('{"frame": "device", "left": {"area_mm2": 1}}', "expected an object with 'boundary_mm'"),
        ('{"frame": "device", "left": {"boundary_mm": [[0, 0], [1, 1]]}}', "M >= 3"),
        (
            '{"frame": "device", "left": {"boundary_mm": [[0,0],[1,1],[1,0],[0,1]]}}',
            "simple polygon",
        ),
        ('{"frame": "device", "left": {"boundary_mm": [[0,0],[1,"a"],[1,0]]}}', "malformed"),
    ],
)
def test_malformed_workspace_files(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(WorkspaceError, match=message):
        load_workspaces(path)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"samples": 10}, "1000 <= samples"),
        ({"samples": 1.5}, "expected an integer"),
        ({"resolution_mm": 0.1}, "0.5 <= resolution_mm <= 50"),
        ({"side": "middle"}, "side must be 'left' or 'right'"),
    ],
)
def test_bad_build_arguments(kwargs: dict, message: str) -> None:
    args = {"side": "left", **kwargs}
    side = args.pop("side")
    with pytest.raises(InputError, match=message):
        build_workspace(Subject(height_mm=1765), Setup(), side, **args)


def test_unreachable_handle_plane_is_a_clear_error() -> None:
    # shoulders 1.1 m above a low handle: the arm cannot get down to the plane
    setup = Setup(d4_mm=1190, handle_height_mm=120, la_mm=120)
    with pytest.raises(WorkspaceError, match="no reachable region at the handle height"):
        build_workspace(Subject(height_mm=1765), setup, "left", samples=10_000)

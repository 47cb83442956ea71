"""Workspace build and DH forward kinematics (FK), beside roboticstoolbox-python and pinocchio.

What is compared, in one run on one machine:

* **FK throughput** (configurations per second) of the 7-DOF left arm of a 1765 mm subject, the
  same chain built three times: rehabarm's :class:`~rehabarm.model.kinematics.DHChain` (batched
  ``positions`` and ``forward``), roboticstoolbox-python (``DHRobot.fkine`` per sample and on a
  trajectory, and its compiled ``ETS.eval`` on a batch) and pinocchio (``forwardKinematics`` +
  ``updateFramePlacement`` called per sample from Python, with the tool frame left in ``data``
  or read out). Before anything is timed, the three are checked to give the same tool transforms
  to 1e-9 on a few hundred seeded configurations; the run aborts if they do not. Each FK figure
  is the best of ``FK_REPEATS`` runs (the least disturbed one).
* **The whole workspace build**, ``build_workspace(..., samples=1_000_000)`` for each side
  (sampling, section, grid, boundary, travel): the median of ``BUILD_REPEATS`` runs.
* **Section points per second**, for reference: rehabarm's exact section (joints 2..7 sampled,
  joint 1 solved onto the handle plane) against the naive way, sampling all 7 joints, plain FK
  and keeping a +-5 mm slab at the handle plane. The slab peer gets rehabarm's fastest FK
  (``positions``), so the gap is the method's, not the FK's. Median of ``BUILD_REPEATS`` runs.

Every random draw comes from one generator seeded with ``SEED``. The table goes to stdout and
the figures, with the versions, the CPU and whether OPENBLAS_CORETYPE was set, to
``bench/results/workspace.json``. Run: ``make bench`` (``.venv/bin/python
bench/bench_workspace.py``).
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import roboticstoolbox as rtb
from spatialmath import SE3

import benchlib
from rehabarm import ArmModel, Setup, Subject, arm_model, build_workspace, build_workspaces
from rehabarm.model.kinematics import DHChain
from rehabarm.model.workspace import section_points

SEED = 0
HEIGHT_MM = 1765
SAMPLES = 1_000_000
CHECK_N = 300
CHECK_TOL = 1e-9
SLAB_HALF_M = 0.005
FK_REPEATS = 5
BUILD_REPEATS = 3

Array = np.ndarray


# --- the same chain in each library ----------------------------------------------------------


def rot_z(theta: float) -> Array:
    """Homogeneous rotation about z by `theta` [rad]."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def rot_x(theta: float) -> Array:
    """Homogeneous rotation about x by `theta` [rad]."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def translation(x: float, y: float, z: float) -> Array:
    """Homogeneous translation [m]."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def fixed_part(chain: DHChain, i: int) -> Array:
    """The joint-independent part ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of DH link `i`."""
    return translation(0, 0, chain.d[i]) @ translation(chain.a[i], 0, 0) @ rot_x(chain.alpha[i])


def rtb_robot(chain: DHChain) -> rtb.DHRobot:
    """`chain` as a roboticstoolbox-python DHRobot (standard DH, same base and tool)."""
    links = [
        rtb.RevoluteDH(d=d, a=a, alpha=alpha, offset=offset)
        for alpha, a, d, offset in zip(chain.alpha, chain.a, chain.d, chain.offset, strict=True)
    ]
    return rtb.DHRobot(links, base=SE3(np.array(chain.base)), tool=SE3(np.array(chain.tool)))


@dataclass(frozen=True)
class PinChain:
    """`chain` as a pinocchio model: one revolute-z joint per DH joint, the tool as a frame."""

    model: pin.Model
    data: pin.Data
    tool_frame: int

    @classmethod
    def from_dh(cls, chain: DHChain) -> PinChain:
        model = pin.Model()
        parent, before = 0, np.array(chain.base)
        for i in range(chain.n_joints):
            placement = pin.SE3(before @ rot_z(chain.offset[i]))
            parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
            before = fixed_part(chain, i)
        tool = pin.Frame("tool", parent, pin.SE3(before @ chain.tool), pin.FrameType.OP_FRAME)
        frame = model.addFrame(tool)
        return cls(model, model.createData(), frame)

    def place(self, q: Array) -> None:
        """FK of one configuration; the tool pose is left in ``data.oMf[tool_frame]``."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.tool_frame)

    def forward(self, q: Array) -> Array:
        """Tool transforms, shape (N, 4, 4), one call per row of `q`."""
        out = np.empty((len(q), 4, 4))
        for k, qk in enumerate(q):
            self.place(qk)
            out[k] = self.data.oMf[self.tool_frame].homogeneous
        return out

    def place_all(self, q: Array) -> None:
        """FK per row of `q`, results left in ``data`` (the cheapest per-sample loop)."""
        for qk in q:
            self.place(qk)

    def positions(self, q: Array) -> Array:
        """Tool positions, shape (N, 3), one call per row of `q`, each read out."""
        out = np.empty((len(q), 3))
        for k, qk in enumerate(q):
            self.place(qk)
            out[k] = self.data.oMf[self.tool_frame].translation
        return out


def left_arm() -> ArmModel:
    """The 7-DOF left arm of a 1765 mm subject at the default bench, in the device frame."""
    return arm_model(Subject(height_mm=HEIGHT_MM), Setup(), "left")


def sample_q(chain: DHChain, n: int, rng: np.random.Generator) -> Array:
    """`n` configurations drawn uniformly within the chain's joint limits, shape (n, 7)."""
    assert chain.qlim is not None
    return rng.uniform(chain.qlim[:, 0], chain.qlim[:, 1], size=(n, chain.n_joints))


# --- the same computation? -------------------------------------------------------------------


def check_same_fk(chain: DHChain, robot: rtb.DHRobot, peer: PinChain, q: Array) -> float:
    """Largest difference between the libraries' tool transforms on `q`; abort above the tol."""
    reference = chain.forward(q)
    others = {
        "rehabarm positions": chain.positions(q),
        "roboticstoolbox DHRobot.fkine": robot.fkine(q).A,
        "roboticstoolbox ETS.eval": robot.ets().eval(q),
        "pinocchio": peer.forward(q),
        "pinocchio positions": peer.positions(q),
    }
    worst = 0.0
    for name, value in others.items():
        value = np.asarray(value)
        expected = reference[:, :3, 3] if value.shape[1:] == (3,) else reference
        err = float(np.max(np.abs(value - expected)))
        if not err <= CHECK_TOL:
            raise SystemExit(
                f"abort: {name} differs from rehabarm DHChain.forward by {err:.3g} (tolerance "
                f"{CHECK_TOL:g}) on {len(q)} configurations: the chains are not the same, so "
                "their timings would not compare the same computation"
            )
        worst = max(worst, err)
    return worst


# --- timing ------------------------------------------------------------------------------------


def run_times(fn: Callable[[], Any], repeats: int) -> tuple[list[float], Any]:
    """Wall-clock seconds of `repeats` calls of `fn` (time.perf_counter), and its last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return times, result


@dataclass(frozen=True)
class FkRow:
    """One FK timing: `n` configurations in `seconds` (best of the repeats)."""

    name: str
    n: int
    seconds: float

    @property
    def per_second(self) -> float:
        return self.n / self.seconds


def time_fk(
    chain: DHChain, robot: rtb.DHRobot, peer: PinChain, rng: np.random.Generator
) -> dict[str, FkRow]:
    """FK throughput of every implementation, by key, rehabarm's first."""
    ets = robot.ets()

    def fkine_each(q: Array) -> list[SE3]:
        return [robot.fkine(qk) for qk in q]

    cases: list[tuple[str, str, int, Callable[[Array], object]]] = [
        ("positions", "rehabarm positions (batched)", SAMPLES, chain.positions),
        ("forward_1e5", "rehabarm forward (batched)", 100_000, chain.forward),
        ("forward", "rehabarm forward (batched)", SAMPLES, chain.forward),
        ("pin_data", "pinocchio per sample, pose left in data", 20_000, peer.place_all),
        ("pin_read", "pinocchio per sample, position read out", 20_000, peer.positions),
        ("rtb_ets", "roboticstoolbox ETS.eval (batched, C)", 100_000, ets.eval),
        ("rtb_loop", "roboticstoolbox DHRobot.fkine per sample", 1_000, fkine_each),
        ("rtb_traj", "roboticstoolbox DHRobot.fkine trajectory", 1_000, robot.fkine),
    ]
    q_all = sample_q(chain, SAMPLES, rng)
    rows = {}
    for key, name, n, fn in cases:
        q = q_all[:n]
        rows[key] = FkRow(name, n, min(run_times(lambda fn=fn, q=q: fn(q), FK_REPEATS)[0]))
    return rows


def time_builds() -> dict[str, dict[str, Any]]:
    """Median wall-clock time of the whole build of each side and of both (``build_workspaces``,
    one thread per side), 1e6 samples."""
    subject, setup = Subject(height_mm=HEIGHT_MM), Setup()
    out = {}
    for side in ("left", "right"):
        times, space = run_times(
            lambda side=side: build_workspace(subject, setup, side, samples=SAMPLES, seed=SEED),
            BUILD_REPEATS,
        )
        out[side] = {
            "median_s": statistics.median(times),
            "runs_s": times,
            "area_mm2": space.area_mm2,
        }
    times, spaces = run_times(
        lambda: build_workspaces(subject, setup, samples=SAMPLES, seed=SEED), BUILD_REPEATS
    )
    out["both"] = {
        "median_s": statistics.median(times),
        "runs_s": times,
        "area_mm2": spaces["left"].area_mm2 + spaces["right"].area_mm2,
    }
    return out


def time_sections(rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Section points at the handle plane per second: rehabarm's exact cut against a slab."""
    arm = left_arm()
    chain, plane = arm.chain, Setup().plane_z_m
    assert chain.qlim is not None
    lo, hi = chain.qlim[1:, 0], chain.qlim[1:, 1]

    def exact() -> int:
        q_rest = rng.uniform(lo, hi, size=(SAMPLES, chain.n_joints - 1))
        return len(section_points(arm, plane, q_rest)[0])

    def slab() -> int:
        z = chain.positions(sample_q(chain, SAMPLES, rng))[:, 2]
        return int(np.count_nonzero(np.abs(z - plane) < SLAB_HALF_M))

    out = {}
    for name, fn in (("exact", exact), ("slab", slab)):
        times, points = run_times(fn, BUILD_REPEATS)
        seconds = statistics.median(times)
        out[name] = {
            "samples": SAMPLES,
            "points": points,
            "median_s": seconds,
            "points_per_s": points / seconds,
        }
    return out


# --- the record -------------------------------------------------------------------------------


def environment() -> dict[str, Any]:
    """Versions, machine and settings that the figures depend on."""
    return benchlib.environment(pinocchio=pin.__version__, roboticstoolbox=rtb.__version__)


def fk_ratios(rows: dict[str, FkRow]) -> dict[str, dict[str, float]]:
    """Throughput of rehabarm's batched positions and forward (N = 1e6) over each row's."""
    ours = {k: rows[k].per_second for k in ("positions", "forward")}
    return {
        key: {k: rate / row.per_second for k, rate in ours.items()} for key, row in rows.items()
    }


def goals(rows: dict[str, FkRow], builds: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The issue's two goals, each with the figures it is judged on (pinocchio's fastest loop)."""
    pin_rate = max(rows[k].per_second for k in ("pin_data", "pin_read"))
    worst = max(builds[side]["median_s"] for side in ("left", "right"))
    return {
        "fk_at_least_pinocchio_per_sample": {
            "met": rows["positions"].per_second >= pin_rate,
            "rehabarm_positions_per_s": rows["positions"].per_second,
            "rehabarm_forward_per_s": rows["forward"].per_second,
            "pinocchio_per_sample_best_per_s": pin_rate,
        },
        "build_under_1_s": {
            "met": worst < 1.0,
            "slowest_side_median_s": worst,
            "both_sides_s": builds["both"]["median_s"],
            "both_under_1_s": builds["both"]["median_s"] < 1.0,
        },
    }


def print_report(record: dict[str, Any], rows: dict[str, FkRow]) -> None:
    """The figures as readable tables on stdout."""
    env = record["environment"]
    print(f"rehabarm workspace/FK benchmark, {env['date']}, {env['cpu']} x{env['cpu_count']}")
    print(
        f"python {env['python']}, numpy {env['numpy']}, pinocchio {env['pinocchio']}, "
        f"roboticstoolbox {env['roboticstoolbox']}, rehabarm {env['rehabarm']} "
        f"({env['rehabarm_source']}), OPENBLAS_CORETYPE {env['openblas_coretype']}"
    )
    print(
        f"other processes used {env['other_cpu_share']:.0%} of the machine's CPU time during the"
        " run (more than a few per cent skews the figures)"
    )
    print(f"chains agree to {record['check']['max_abs_diff']:.1e} on {CHECK_N} configurations\n")
    print(
        f"FK, 7-DOF left arm, best of {FK_REPEATS}; pos/x, fwd/x: throughput of rehabarm "
        f"positions, forward (N = {SAMPLES:.0e}) over the row's"
    )
    print(f"{'':44} {'N':>9} {'s':>8} {'configs/s':>10} {'pos/x':>7} {'fwd/x':>7}")
    for key, row in rows.items():
        ratio = record["fk_ratios"][key]
        print(
            f"{row.name:44} {row.n:>9} {row.seconds:>8.4f} {row.per_second:>10.3g} "
            f"{ratio['positions']:>7.2f} {ratio['forward']:>7.2f}"
        )
    print(f"\nbuild_workspace, {SAMPLES:.0e} samples, median of {BUILD_REPEATS}")
    for side, b in record["build"].items():
        runs = ", ".join(f"{t:.3f}" for t in b["runs_s"])
        print(f"  {side:5} {b['median_s']:.3f} s   (runs {runs} s; area {b['area_mm2']:.0f} mm2)")
    print(f"\nsection points at the handle plane, {SAMPLES:.0e} samples, median of {BUILD_REPEATS}")
    for name, s in record["section"].items():
        print(
            f"  {name:5} {s['points']:>8} points in {s['median_s']:.3f} s = "
            f"{s['points_per_s']:.3g} points/s"
        )
    fk, build = record["goals"].values()
    print(
        f"\ngoal FK >= pinocchio per sample: {'met' if fk['met'] else 'MISSED'} "
        f"({fk['rehabarm_positions_per_s']:.3g} vs {fk['pinocchio_per_sample_best_per_s']:.3g}"
        " configs/s)"
    )
    print(
        f"goal build < 1 s: {'met' if build['met'] else 'MISSED'} (slowest side "
        f"{build['slowest_side_median_s']:.3f} s; both sides, one thread each, "
        f"{build['both_sides_s']:.3f} s)"
    )


def main() -> None:
    env, cpu_start, wall_start = environment(), benchlib.cpu_seconds(), time.perf_counter()
    rng = np.random.default_rng(SEED)
    chain = left_arm().chain
    robot, peer = rtb_robot(chain), PinChain.from_dh(chain)
    max_diff = check_same_fk(chain, robot, peer, sample_q(chain, CHECK_N, rng))
    rows = time_fk(chain, robot, peer, rng)
    builds = time_builds()
    sections = time_sections(rng)
    record = {
        "environment": {
            **env,
            "other_cpu_share": benchlib.other_cpu_share(
                cpu_start, time.perf_counter() - wall_start
            ),
        },
        "method": {
            "fk": f"best of {FK_REPEATS} runs",
            "build": f"median of {BUILD_REPEATS} runs",
            "seed": SEED,
        },
        "check": {"configurations": CHECK_N, "tolerance": CHECK_TOL, "max_abs_diff": max_diff},
        "fk": {k: {**asdict(r), "per_second": r.per_second} for k, r in rows.items()},
        "fk_ratios": fk_ratios(rows),
        "build": builds,
        "section": sections,
        "goals": goals(rows, builds),
    }
    print_report(record, rows)
    path = benchlib.write_results("workspace", record)
    print(f"\nwrote {path.relative_to(benchlib.REPO)}", file=sys.stderr)


if __name__ == "__main__":
    main()

"""What crosses the binding: the bench and the controller as named entries, the settings models
and the devices as objects, the tasks as typed values (rehabarm.control.core_args, tasks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rehabarm import Setup, Subject, _core, build_workspaces
from rehabarm.control.core_args import core_bench, core_controller, task_starts
from rehabarm.control.devices import SIM_LAG_S, SimDevice, VirtualSubject
from rehabarm.control.settings import CouplingSettings, FieldSettings, LoopSettings
from rehabarm.control.tasks import REST, Reach, Trace
from rehabarm.errors import InputError


@pytest.fixture(scope="module")
def spaces() -> dict:
    return build_workspaces(Subject(height_mm=1765), Setup(), samples=50_000, seed=0)


A, B = (-0.40, 0.20), (-0.23, 0.05)
MIRROR = ((0.40, 0.20), (0.23, 0.05))


def run(spaces: dict, device: SimDevice, rounds: list, **bench_kw: object) -> dict:
    setup = Setup()
    tasks = rounds[0][:2]
    bench = core_bench(spaces, setup, 5.0, task_starts(tasks, setup.plane_z_m))
    bench.update(bench_kw)
    controller = core_controller(
        [0.05, 0.05], [400.0, 400.0], setup.limits,
        FieldSettings(), CouplingSettings(), LoopSettings(),
    )  # fmt: skip
    return _core.simulate(bench, controller, device.subject, device.lag_s, rounds)


def reach_round(duration_s: float = 1.0) -> tuple:
    return (Reach(A, B, duration_s), Reach(*MIRROR, duration_s), duration_s + 0.2)


def test_tasks_know_where_they_start() -> None:
    path = [(0.0, 0.0), (0.1, 0.0), (0.1, 0.1)]
    assert Reach(np.array(A), B, 1.0).start_m == A
    assert Trace(np.array(path), 0.1).start_m == (0.0, 0.0)
    assert REST.start_m == (0.0, 0.0)
    assert [t.kind for t in (Reach(A, B, 1.0), Trace(path, 0.1), REST)] == [
        "reach", "trace", "rest",
    ]  # fmt: skip


def test_a_trace_needs_three_points() -> None:
    with pytest.raises(InputError, match="3 or more"):
        Trace([(0.0, 0.0), (0.1, 0.0)], 0.1)


def test_an_unknown_task_kind_is_refused_by_name(spaces: dict) -> None:
    @dataclass(frozen=True)
    class Swim:
        kind = "swim"
        start_m = A

    with pytest.raises(InputError, match=r'"swim".*reach, trace or rest'):
        run(spaces, SimDevice(), [(Swim(), REST, 1.0)])


def test_a_missing_bench_entry_is_named(spaces: dict) -> None:
    setup = Setup()
    bench = core_bench(spaces, setup, 5.0)
    del bench["walls"]
    controller = core_controller(
        [0.05, 0.05], [400.0, 400.0], setup.limits,
        FieldSettings(), CouplingSettings(), LoopSettings(),
    )  # fmt: skip
    device = SimDevice()
    with pytest.raises(Exception, match="walls"):
        _core.simulate(bench, controller, device.subject, device.lag_s, [reach_round()])


def test_the_sim_lag_is_the_cores_default_and_a_parameter(spaces: dict) -> None:
    assert SimDevice().lag_s == SIM_LAG_S == _core.core_defaults()["sim_lag_s"]
    with pytest.raises(InputError, match="lag_s"):
        SimDevice(lag_s=-0.001)
    rounds = [reach_round()]
    quick = run(spaces, SimDevice(lag_s=0.0), rounds)
    same = run(spaces, SimDevice(lag_s=SIM_LAG_S), rounds)
    slow = run(spaces, SimDevice(lag_s=0.05), rounds)
    assert np.array_equal(same["position_m"], run(spaces, SimDevice(), rounds)["position_m"])

    def travelled(out: dict, ticks: int) -> float:  # the left handle's path over the first ticks
        p = out["position_m"][:ticks, 0]
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    # a servo that lags more has moved less, early in the reach
    assert travelled(quick, 150) > travelled(same, 150) > travelled(slow, 150)


def test_the_subjects_seed_and_scores_cross(spaces: dict) -> None:
    rounds = [reach_round()]
    base = run(spaces, SimDevice(VirtualSubject(seed=1)), rounds)
    again = run(spaces, SimDevice(VirtualSubject(seed=1)), rounds)
    other = run(spaces, SimDevice(VirtualSubject(seed=2)), rounds)
    weak = run(spaces, SimDevice(VirtualSubject({"left": 20.0, "right": 66.0}, seed=1)), rounds)
    assert np.array_equal(base["force_human_n"], again["force_human_n"])
    assert not np.array_equal(base["force_human_n"], other["force_human_n"])
    # the impaired left arm differs, the right is the same healthy arm with the same seed
    assert not np.array_equal(base["force_human_n"][:, 0], weak["force_human_n"][:, 0])
    assert np.array_equal(base["force_human_n"][:, 1], weak["force_human_n"][:, 1])

"""``rehabarm demo`` end to end, and where its time goes, beside the simulation alone.

* **rehabarm demo** (the main job): the paper's two virtual subjects through both experiments
  (the in-silico pre-training sweep included), every round and 1 kHz sample stored in a fresh
  SQLite file, four HTML reports. Its JSON splits the wall time: the real-time loop (the
  simulation, through ``ControlLoop``), the store, the pre-training, the reports; the rest is
  the rounds' indicators and learning and the workspaces.
* **the simulation alone** (the peer): the same rounds (the plan of both protocols and the
  pre-training's as many rounds of the same lengths) through ``rehabarm._core.simulate``, the
  straight path with no measurement, learning, storage or report: what the demo's goal ("most
  of it not in the simulation") is measured against.

One run of each. Run: ``make bench`` (or ``python bench/bench_demo.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import benchlib
from rehabarm import Setup, Subject, build_workspaces
from rehabarm.apps.demo import DEMO_HEIGHTS_MM
from rehabarm.control.devices import SimDevice
from rehabarm.session.plan import plan_rounds
from rehabarm.session.protocol import read_protocol
from rehabarm.session.simulate import simulate_planned


def simulation_alone(height_mm: float) -> tuple[float, float]:
    """Wall and simulated seconds of one subject's rounds through _core.simulate."""
    setup = Setup()
    spaces = build_workspaces(Subject(height_mm=height_mm), setup, samples=1_000_000, seed=0)
    wall = simulated = 0.0
    for name in ("experiment1", "experiment2"):
        protocol = read_protocol(name).protocol
        rounds = plan_rounds(protocol, spaces)
        if name == "experiment2":  # the pre-training's rounds: as many again, same lengths
            rounds = rounds * (1 + protocol.difficulty.pretrain_rounds // len(rounds))
        out = simulate_planned(rounds, spaces, setup, protocol, (0.05, 0.05), (400.0, 400.0),
                               SimDevice())  # fmt: skip
        wall += out["sim_wall_s"]
        simulated += out["simulated_s"]
    return wall, simulated


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        exe = str(Path(sys.executable).with_name("rehabarm"))
        began = time.perf_counter()
        machine = benchlib.cpu_seconds()
        run = subprocess.run(
            [exe, "demo", "--out", f"{tmp}/out", "--db", f"sqlite:///{tmp}/demo.db", "--json"],
            capture_output=True,
            text=True,
            check=True,
        )
        wall = time.perf_counter() - began
        other = benchlib.other_cpu_share(machine, wall)
        demo = json.loads(run.stdout)
        db_mb = Path(f"{tmp}/demo.db").stat().st_size / 1e6
    timing = demo["timing"]
    alone = [simulation_alone(h) for h in DEMO_HEIGHTS_MM]
    alone_wall = sum(a[0] for a in alone)
    record = {
        "environment": benchlib.environment(),
        "demo_wall_s": round(wall, 2),
        "demo_timing_s": timing,
        "database_mb": round(db_mb, 1),
        "simulation_alone_wall_s": round(alone_wall, 3),
        "simulation_alone_simulated_s": round(sum(a[1] for a in alone), 1),
        "loop_share_of_demo": round(timing["loop_s"] / timing["wall_s"], 3),
        "demo_over_simulation_alone": round(wall / alone_wall, 1),
        "other_processes_cpu_share": round(other, 3),
        "goal": "well under a minute, most of it not in the simulation",
    }
    path = benchlib.write_results("demo", record)
    print(json.dumps(record, indent=2))
    print(f"-> {path}")


if __name__ == "__main__":
    main()

"""Fit the virtual subject's comfortable effort F_c to the paper's learned k (Tables 1-2).

Runs experiment 2 in silico (pre-training included) for both demo subjects at each effort of a
grid, and scores each by the RMS of log(k / k_paper) over the four levels, both sides and both
subjects, against the mean of the paper's two subjects per level and side (the paper does not
say which of its subjects is the taller). The effort with the smallest score is the fit;
``SubjectParams::healthy`` (crates/rehabarm-sim/src/subject.rs) holds it.

    .venv/bin/python tools/calibrate_effort.py [--efforts 3.0,3.5,...] [--seed 0]

Everything else the experiments report (the t-tests, the RMSE, eta) is a prediction.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from rehabarm import Setup, Subject, build_workspaces
from rehabarm.control.devices import SimDevice, VirtualSubject
from rehabarm.report import analysis
from rehabarm.session.protocol import read_protocol
from rehabarm.session.runner import RunOptions, SessionRunner

HEIGHTS_MM = (1750.0, 1780.0)
ETA0 = {"left": 530.0, "right": 560.0}  # the paper's result of experiment 1


def learned_k(args: tuple[float, float, int]) -> dict[str, list[float]]:
    """k per level and side that experiment 2 learns for one subject and effort."""
    height_mm, effort_n, seed = args
    subject = Subject(height_mm=height_mm)
    spaces = build_workspaces(subject, Setup(), samples=1_000_000, seed=0)
    result = SessionRunner(
        read_protocol("experiment2"),
        subject,
        device=SimDevice(VirtualSubject(effort_n=effort_n, seed=seed)),
        workspaces=spaces,
        options=RunOptions(seed=seed, eta0=ETA0),
    ).run()
    return analysis.k_per_level(result.rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--efforts", default="3.0,3.5,4.0,4.5,5.0")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    efforts = [float(e) for e in args.efforts.split(",")]
    jobs = [(h, e, args.seed) for e in efforts for h in HEIGHTS_MM]
    with ProcessPoolExecutor(max_workers=2) as pool:
        ks = list(pool.map(learned_k, jobs))
    paper = analysis.PAPER_K_PER_LEVEL.mean(axis=0)  # (4, 2)
    print("F_c [N]  RMS log error  k per level (left), 1750 mm | 1780 mm")
    scores = []
    for i, effort in enumerate(efforts):
        pair = ks[2 * i : 2 * i + 2]
        # both subjects weigh alike: the RMS of their two RMS errors
        score = float(np.sqrt(np.mean([analysis.paper_k_error(k) ** 2 for k in pair])))
        scores.append(score)
        left = " | ".join(" ".join(f"{v:.4f}" for v in k["left"]) for k in pair)
        print(f"{effort:7.2f}  {score:13.3f}  {left}")
    print(f"paper (mean of the two subjects, left): {' '.join(f'{v:.4f}' for v in paper[:, 0])}")
    print(f"best: F_c = {efforts[int(np.argmin(scores))]:g} N")


if __name__ == "__main__":
    main()

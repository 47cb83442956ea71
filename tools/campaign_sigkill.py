"""The SIGKILL campaign (docs/safety.md, "Campaigns"): a session killed at random moments.

Usage: ``python tools/campaign_sigkill.py [--kills 20] [--seed 0] [--backend B]``, B one of
sqlite, postgresql, both (the default).

Each kill starts ``rehabarm session run`` (the command line's own code) on a protocol of
many short rounds, in silico, paced in real time (the dashboard's way of running a simulated
session), and kills it with SIGKILL at a seeded random moment. The runner's own callbacks
(``progress`` after each stored round, ``live`` after each part of a round reached the store's
writer) are logged, unbuffered, with the monotonic time: they are what the process had done.
After each kill the store is reopened and must mark the session aborted; every round the
process had finished must be stored whole (its row, and as many samples as it logged); and
the samples lost of the round in progress are counted against the ticks the loop had run by
the kill (the loop's clock in real time is the monotonic clock less its start, bounded from
the log). A PostgreSQL server is started for the run (``tests/pg.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LIMIT_MS = 100.0  #: what a crash may lose (DESIGN.md, "Data")

#: Many short rounds: far more than a kill lets the session run.
PROTOCOL = """\
name = "kills"
[[phases]]
name = "reach"
rounds = 400
task = "reach"
k = 0.08
duration_s = 0.4
rest_s = 0.1
"""


def child(url: str, log_path: str, protocol_path: str) -> None:
    """Run ``rehabarm session run`` with the runner paced in real time and its events logged
    (the command line has no option for either; the runner has both)."""
    import rehabarm.session.runner as session_module
    from rehabarm.apps.cli import main
    from rehabarm.session.events import RoundFinished, RoundStarted, SamplesArrived, SessionEvent

    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)

    def say(line: str) -> None:
        os.write(log, f"{line} {time.monotonic():.6f}\n".encode())

    def listen(event: SessionEvent) -> None:
        if isinstance(event, SamplesArrived) and event.round is not None:
            t = event.columns["t_s"]
            say(f"samples {event.round} {t[0]:.6f} {t[-1]:.6f} {len(t)}")
        elif isinstance(event, RoundStarted):
            say(f"state {event.round}")
        elif isinstance(event, RoundFinished):
            say(f"done {event.done}")

    class Logged(session_module.SessionRunner):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            kwargs["options"] = dataclasses.replace(kwargs["options"], realtime=True)
            super().__init__(*args, listener=listen, **kwargs)

    session_module.SessionRunner = Logged  # type: ignore[misc]
    say("start")
    main(["session", "run", "--protocol", protocol_path, "--height-mm", "1750", "--db", url])


@dataclass
class Kill:
    """One kill's figures."""

    backend: str
    finished: int  #: rounds the process had stored (its progress callback)
    stored: int  #: rounds in the store after the kill
    partial_rows: int  #: samples stored of the round in progress
    produced_rows: int  #: ticks the loop had run of that round by the kill (an upper bound)
    lost_ms: float
    problems: list[str]


def parse(log: Path) -> tuple[dict[int, list[tuple[float, float, int, float]]], list, int]:
    """The log: each round's logged parts (t0, t_last, rows, wall), the 'state' lines
    (round, wall), and the rounds stored by the process."""
    parts: dict[int, list[tuple[float, float, int, float]]] = {}
    states, done = [], 0
    for line in log.read_text().splitlines():
        f = line.split()
        if f[0] == "samples" and len(f) == 6:
            parts.setdefault(int(f[1]), []).append(
                (float(f[2]), float(f[3]), int(f[4]), float(f[5]))
            )
        elif f[0] == "state" and len(f) == 3:
            states.append((int(f[1]), float(f[2])))
        elif f[0] == "done" and len(f) == 3:
            done = int(f[1])
    return parts, states, done


def one_kill(url: str, backend: str, delay_s: float, work: Path) -> Kill:
    """Start the session, kill it `delay_s` after its first samples, check the store."""
    from rehabarm.store import ABORT_REASON, open_store

    log = work / "runner.log"
    log.unlink(missing_ok=True)
    protocol = work / "kills.toml"
    protocol.write_text(PROTOCOL, encoding="utf-8")
    environ = {k: v for k, v in os.environ.items() if k != "REHABARM_DB"}
    proc = subprocess.Popen(
        [sys.executable, __file__, "--child", url, str(log), str(protocol)],
        cwd=work, env=environ, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120.0
        while not (log.exists() and "\nsamples " in f"\n{log.read_text()}"):
            if proc.poll() is not None:
                raise RuntimeError(f"the session ended before it ran: {proc.stderr.read()!r}")
            if time.monotonic() > deadline:
                raise RuntimeError("the session ran no round within 120 s")
            time.sleep(0.01)
        time.sleep(delay_s)
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()  # type: ignore[union-attr]
    parts, states, finished = parse(log)
    problems: list[str] = []
    with open_store(url) as store:  # marks the dead process's session aborted
        [info] = store.sessions()
        if (info.status, info.reason) != ("aborted", ABORT_REASON):
            problems.append(f"session {info.status!r} ({info.reason!r}), not aborted")
        stored = store.rounds(info.id)
        if [r.index for r in stored] != list(range(len(stored))):
            problems.append(f"stored rounds {[r.index for r in stored]}")
        if not finished <= len(stored) <= finished + 1:
            problems.append(f"{finished} rounds finished, {len(stored)} stored")
        for r in stored:
            rows = store.samples(info.id, round=r.index).num_rows
            logged = sum(p[2] for p in parts.get(r.index, []))
            if r.status != "done" or rows != logged:
                problems.append(f"round {r.index}: {r.status}, {rows} samples of {logged}")
        k = len(stored)
        partial = store.samples(info.id, round=k).num_rows
        beyond = [i for i in set(store.samples(info.id)["round"].to_pylist()) if i > k]
        if beyond:
            problems.append(f"samples of rounds {beyond} after the round in progress")
    # the loop's clock is the monotonic clock less its start: bounded by each logged part
    start = min(w - t_last for ps in parts.values() for (_, t_last, _, w) in ps)
    full = max((sum(p[2] for p in parts[i]) for i in range(k) if i in parts), default=10**9)
    if k in parts:
        produced = round((killed_at - start - parts[k][0][0]) * 1e3) + 1
    else:  # no part of it reached the log: the round began after its 'state' line at most
        began = max((w for i, w in states if i == k), default=killed_at)
        produced = round((killed_at - began) * 1e3)
    produced = max(0, min(produced, full))
    lost_ms = max(0, produced - partial) * 1.0
    if lost_ms > LIMIT_MS:
        problems.append(f"{lost_ms:.0f} ms of samples lost of round {k}")
    return Kill(backend, finished, len(stored), partial, produced, lost_ms, problems)


def campaign(kills: int, seed: int, backends: list[str], out=print) -> list[Kill]:
    """`kills` kills on each backend, at moments drawn from `seed`; each kill's figures."""
    sys.path.insert(0, str(ROOT / "tests"))
    from pg import PostgresServer

    rng = random.Random(seed)
    results: list[Kill] = []
    server = None
    try:
        for backend in backends:
            if backend == "postgresql":
                server = PostgresServer()
                server.start()
            for i in range(kills):
                with tempfile.TemporaryDirectory(prefix="rehabarm-kill-") as tmp:
                    work = Path(tmp)
                    url = (
                        server.create_database("kill")
                        if server is not None and backend == "postgresql"
                        else f"sqlite:///{work / 'killed.db'}"
                    )
                    delay = rng.uniform(0.2, 4.0)
                    kill = one_kill(url, backend, delay, work)
                    results.append(kill)
                    out(
                        f"sigkill: {backend} kill {i + 1} at {delay:.3f} s: rounds finished "
                        f"{kill.finished}, stored {kill.stored}; round in progress: "
                        f"{kill.partial_rows} of {kill.produced_rows} samples stored, "
                        f"{kill.lost_ms:.0f} ms lost{'; ' if kill.problems else ''}"
                        f"{'; '.join(kill.problems)}"
                    )
    finally:
        if server is not None:
            server.stop()
    for backend in backends:
        mine = [k for k in results if k.backend == backend]
        out(
            f"sigkill: {backend}: {len(mine)} kills, rounds finished "
            f"{sum(k.finished for k in mine)}, stored {sum(k.stored for k in mine)}, "
            f"finished rounds lost "
            f"{sum(max(0, k.finished - k.stored) for k in mine)}, worst loss of samples "
            f"{max((k.lost_ms for k in mine), default=0):.0f} ms, kills with a problem "
            f"{sum(bool(k.problems) for k in mine)}"
        )
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--backend", choices=["sqlite", "postgresql", "both"], default="both")
    parser.add_argument("--child", nargs=3, metavar=("URL", "LOG", "PROTOCOL"))
    args = parser.parse_args()
    if args.child:
        child(*args.child)
        return 0
    backends = ["sqlite", "postgresql"] if args.backend == "both" else [args.backend]
    results = campaign(args.kills, args.seed, backends)
    return 1 if any(k.problems for k in results) else 0


if __name__ == "__main__":
    sys.exit(main())

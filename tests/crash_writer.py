"""A session writing 1 kHz samples in real time until it is killed (by test_store.py).

Usage: ``python crash_writer.py URL LOG``. Every 50 ms of wall time it appends 50 rows (as the
1 kHz loop would), and every 20 appends (1 s) finishes a round. After each call it writes a
line to LOG, unbuffered, so the test knows what had returned when it sent SIGKILL:
``session ID``, ``batch ROUND FIRST_TICK ROWS WALL_S`` (time.time() after append returned),
``round INDEX``. It stops by itself after 30 s.
"""

from __future__ import annotations

import os
import sys
import time

from rehabarm.store import open_store
from storedata import PROTOCOL, SETUP, SUBJECT, round_record, sample_table

BATCH = 50
BATCHES_PER_ROUND = 20


def main(url: str, log_path: str) -> None:
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)

    def say(line: str) -> None:
        os.write(log, (line + "\n").encode())

    store = open_store(url)
    subject = store.ensure_subject("CRASH1", SUBJECT)
    setup = store.ensure_setup(SETUP)
    session = store.start_session(subject, setup, "crash", PROTOCOL, {}, "test", 7)
    writer = store.sample_writer(session, flush_interval_s=0.05)
    say(f"session {session}")
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < 30.0:
        round_index, i = divmod(k, BATCHES_PER_ROUND)
        time.sleep(max(0.0, start + k * BATCH * 1e-3 - time.monotonic()))
        tick = i * BATCH  # t_s counts from the round's start
        writer.append(round_index, sample_table(round_index, BATCH, tick))
        say(f"batch {round_index} {tick} {BATCH} {time.time():.6f}")
        if i == BATCHES_PER_ROUND - 1:
            store.finish_round(session, round_record(round_index))
            say(f"round {round_index}")
        k += 1
    store.finish_session(session, "finished")
    store.close()


if __name__ == "__main__":
    main(*sys.argv[1:])

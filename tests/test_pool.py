"""The native process pool: every worker starts with the pool, a failing start is reported."""

import concurrent.futures
import multiprocessing
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taskpose_mjx.sim import boundary

sys.path.insert(0, str(Path(__file__).parent))
import pool_probe  # noqa: E402  (the workers import it from the tests' folder)

# 0.6 MB of init arguments, a real mesh's hulls' size: each worker's start then blocks until the
# child has read them, which is what made an on-demand pool start workers inside its dispatches.
PAYLOAD = np.zeros(75_000)


def make_pool(workers: int, fail: bool = False) -> boundary.PoolSimulator:
    return boundary.PoolSimulator(
        pool_probe.init_with_payload,
        (PAYLOAD, fail),
        pool_probe.code_by_sign,
        workers=workers,
        batch_size=12,
        steps_per_cell=1,
        config=None,
        metadata={},
    )


def test_every_worker_is_running_before_the_first_dispatch():
    before = {p.pid for p in multiprocessing.active_children()}
    pool = make_pool(workers=3)
    try:
        started = {p.pid for p in multiprocessing.active_children()} - before
        assert len(started) == 3
        errors = np.zeros((12, 6))
        errors[::3, 0] = 0.01
        codes = boundary.run_batches(pool, errors)
        np.testing.assert_array_equal(codes, np.where(errors[:, 0] > 0, 2, 1))
        # The dispatch ran on the workers started with the pool, none started for it.
        assert {p.pid for p in multiprocessing.active_children()} - before == started
    finally:
        pool.close()


def test_a_worker_whose_init_fails_is_reported_when_the_pool_starts():
    with pytest.raises(concurrent.futures.process.BrokenProcessPool):
        make_pool(workers=2, fail=True)


def test_a_process_ending_by_os_exit_after_the_pool_started_reports_no_leaked_semaphore():
    # The CLI ends by os._exit after Ctrl-C; a semaphore still registered then is reported by
    # multiprocessing's resource tracker as leaked, on stderr, after the CLI's last line.
    code = """
import os, sys
sys.path.insert(0, sys.argv[1])
from test_pool import make_pool
pool = make_pool(workers=2)
pool.close()
os._exit(0)
"""
    here = str(Path(__file__).parent)
    proc = subprocess.run([sys.executable, "-c", code, here], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr, proc.stderr

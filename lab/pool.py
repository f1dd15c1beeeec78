"""Episodes in parallel: a small process pool, progress on stderr, stdout kept for JSON.

Each worker process builds its own Site and pipeline per episode (pybullet clients, torch
and the trackers are per process). Workers start by spawn, never fork: the parent may hold
torch or pybullet state that must not be copied into a child.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

from tqdm import tqdm

J = TypeVar("J")
R = TypeVar("R")

#: The machine has two cores, shared with the rest of the team.
DEFAULT_WORKERS = 2


def _init_worker() -> None:
    # Native libraries (pybullet's banner) print on fd 1; in a worker it must not reach the
    # parent's stdout, which carries the evaluation's JSON.
    os.dup2(2, 1)
    import cv2

    cv2.setNumThreads(1)  # one core per worker; two workers already fill the machine


def run_jobs(
    fn: Callable[[J], R],
    jobs: Sequence[J],
    *,
    workers: int = DEFAULT_WORKERS,
    desc: str = "episodes",
    progress: bool = True,
) -> Iterator[R]:
    """fn(job) for every job, results as they finish (not in job order).

    workers <= 1 (or a single job) runs in this process, which keeps tests and debugging
    simple; fn must then be safe to call here.
    """
    bar = tqdm(total=len(jobs), desc=desc, file=sys.stderr, disable=not progress, unit="ep")
    try:
        if workers <= 1 or len(jobs) <= 1:
            import cv2

            cv2.setNumThreads(1)
            for job in jobs:
                yield fn(job)
                bar.update(1)
            return
        context = multiprocessing.get_context("spawn")
        with context.Pool(min(workers, len(jobs)), initializer=_init_worker) as pool:
            for result in pool.imap_unordered(fn, jobs, chunksize=1):
                yield result
                bar.update(1)
    finally:
        bar.close()


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send fd 1 to stderr for the duration (pybullet prints its banner on stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)

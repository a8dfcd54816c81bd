"""Where the study's jobs run: a local process pool by default, a Ray cluster when given its address.

Both call the same job function with the same arguments, and jobs are deterministic (seeded, one torch
thread, fixed evaluation batches), so results are identical either way.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from vins_lerobot.cli import as_completed, release_named_semaphores


def run_jobs(fn: Callable, jobs: list, workers: int | None = None, ray_address: str | None = None
             ) -> Iterator[tuple[Any, Any, BaseException | None]]:
    """Yield (job, result, error) as jobs finish; a crashed job yields its exception instead of a result."""
    if not jobs:
        return
    if ray_address:
        yield from _run_ray(fn, jobs, ray_address)
        return
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        for job in jobs:
            try:
                yield job, fn(job), None
            except Exception as e:  # reported by the caller, never dropped
                yield job, None, e
        return
    # spawn: a fresh interpreter per worker, so no torch or MuJoCo state is inherited mid-flight
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_stop_cleanly_on_sigterm)
    try:
        futures = {pool.submit(fn, job): job for job in jobs}
        for future in as_completed(futures):
            error = future.exception()
            yield futures[future], None if error else future.result(), error
    except BaseException:  # Ctrl-C, SIGTERM, a closed generator: stop the workers, do not wait for every job
        processes = list(getattr(pool, "_processes", {}).values())
        for process in processes:
            process.terminate()
        deadline = time.monotonic() + 60  # a loaded machine can take a while to run each worker's SIGTERM handler
        for process in processes:
            process.join(timeout=max(0.0, deadline - time.monotonic()))
        for process in processes:  # one that has not honoured SIGTERM by now would hold shutdown forever
            if process.is_alive():
                process.kill()
                process.join(timeout=5)
        # no wait: on Python 3.11 the pool's manager thread can block on a worker that was stopped mid-job
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _stop_cleanly_on_sigterm() -> None:
    """In a worker: SIGTERM (the pool being stopped) releases the worker's semaphores (tqdm's lock) with the
    resource tracker, which would otherwise warn of leaks after the CLI's last line, then exits."""
    import signal

    def stop(signum, frame):
        release_named_semaphores()
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, stop)


def run_and_report(fn: Callable, jobs: list, workers: int | None, ray_address: str | None,
                   name: Callable[[Any], str], summary: Callable[[Any], str]) -> int:
    """Run the jobs (local pool or Ray), printing a line for each as it finishes; returns how many failed."""
    failed = 0
    for i, (job, result, error) in enumerate(run_jobs(fn, jobs, workers, ray_address), 1):
        failed += error is not None
        text = f"FAILED {name(job)}: {error!r}" if error is not None else f"{name(job)}: {summary(result)}"
        print(f"[{i}/{len(jobs)}] {text}", flush=True)
    return failed


def _run_ray(fn: Callable, jobs: list, address: str):
    import ray

    if not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(fn)
    pending = {remote.remote(job): job for job in jobs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)  # timed, as the local pool's: Ctrl-C at once
        if not done:
            continue
        ref = done[0]
        job = pending.pop(ref)
        try:
            yield job, ray.get(ref), None
        except Exception as e:
            yield job, None, e

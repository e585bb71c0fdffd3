"""Run many independent `RunSpec`s: in this process, in a local process pool, or on Ray.

Every backend calls the same `execute` and every run writes its own folder, so the files, and
the results read back from them, are the same whichever backend ran them.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from savmarl.errors import SavmarlError
from savmarl.experiments.runs import RunSpec, execute, is_done
from savmarl.io import make_folder
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import BACKENDS

# Rough seconds per simulated week of atlanta21 on one core, to start the longest runs first
# so that no worker is left with a long run at the end. Results do not depend on the order.
# A learner's is in its registry entry.
_WEEK_COST = {"lp": 1.4, "imbalance": 0.3}


def setup_worker() -> None:
    """Per-process settings of a run: one torch thread (the networks are small, and more
    threads would fight the other workers). Nothing is seeded here; `execute` seeds its run."""
    import torch

    torch.set_num_threads(1)


PARENT_POLL_S = 0.5
"""How often a pool worker checks that the process that started it is still alive."""


def setup_pool_worker() -> None:
    """`setup_worker`, and a watchdog: the worker exits when its parent dies.

    A SIGKILLed experiment cannot stop its pool, and each worker holds a few hundred MB; the
    watchdog sees the parent go (the worker is adopted by another process, so its parent id
    changes) and ends the worker at once. The run it was in is left as a kill leaves it: its
    last checkpoint and weeks are intact, its lock is released, and a rerun resumes it.
    """
    setup_worker()
    watch_parent(os.getppid())


def watch_parent(parent: int, poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Start a daemon thread that ends this process as soon as its parent is not ``parent``."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(3)  # no cleanup handlers: the parent that would collect the result is gone

    thread = threading.Thread(target=watch, name="savmarl-parent-watchdog", daemon=True)
    thread.start()
    return thread


def run_in_worker(spec: RunSpec, run_dir: str, tensorboard: bool = True) -> str:
    """`execute` in a worker process; an error comes back as a picklable `SavmarlError`."""
    setup_worker()
    try:
        return str(execute(spec, run_dir, tensorboard=tensorboard))
    except SavmarlError as error:
        # savmarl's error types take several constructor arguments and do not unpickle
        raise SavmarlError(f"run {spec.run_id}: {error}") from None


def run_specs(
    specs: Sequence[RunSpec],
    run_dir: str | os.PathLike,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    tensorboard: bool = True,
) -> list[Path]:
    """Run every spec not yet complete and return the run folders, in the order of ``specs``.

    ``backend="local"`` runs in this process when ``workers == 1`` and in a pool of
    ``workers`` spawned processes otherwise. ``backend="ray"`` runs on the Ray cluster at
    ``address``, or on a local Ray instance with ``workers`` CPUs. Progress bars go to stderr.
    ``tensorboard``: each training run writes event files in its folder's ``tb/``.
    """
    check_choice("backend", backend, BACKENDS)
    check_integer("workers", workers, 1)
    run_dir = Path(run_dir).resolve()
    make_folder(run_dir)
    unique = list(dict.fromkeys(specs))  # experiments may name one run twice
    pending = [spec for spec in unique if not is_done(spec, run_dir)]
    bar = _bar(progress, total=len(unique), initial=len(unique) - len(pending), desc="runs")
    try:
        if pending and backend == "ray":
            _run_ray(longest_first(pending), run_dir, workers, address, bar, tensorboard)
        elif pending and workers > 1:
            _run_pool(longest_first(pending), run_dir, workers, bar, tensorboard)
        elif pending:
            _run_serial(pending, run_dir, bar, progress, tensorboard)
    finally:
        bar.close()
    return [run_dir / spec.run_id for spec in specs]


def longest_first(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """The specs by decreasing expected run time (ties keep their order)."""

    def cost(spec: RunSpec) -> float:
        # zone agents run their network once per zone: about 2.5 times the planner's time
        per_zone = 2.5 if spec.sharing != "centralised" else 1.0
        learner = ALGORITHMS.get(spec.method) if spec.kind == "train" else None
        week = learner.week_cost_s if learner else _WEEK_COST.get(spec.method, 0.2)
        return spec.weeks * week * per_zone

    return sorted(specs, key=lambda spec: -cost(spec))


def _run_serial(
    pending: list[RunSpec], run_dir: Path, bar, progress: bool, tensorboard: bool = True
) -> None:
    setup_worker()
    for spec in pending:
        weeks = _bar(progress, total=spec.weeks, initial=0, desc=spec.run_id, leave=False)

        def on_week(record, weeks=weeks) -> None:
            weeks.n = record.week + 1  # a resumed run starts past 0
            weeks.refresh()

        try:
            execute(spec, run_dir, on_week=on_week, tensorboard=tensorboard)
        finally:
            weeks.close()
        bar.update(1)


def _run_pool(
    pending: list[RunSpec], run_dir: Path, workers: int, bar, tensorboard: bool = True
) -> None:
    # spawn, not fork: torch and numba state must not be copied half-initialised
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=min(workers, len(pending)), mp_context=context, initializer=setup_pool_worker
    ) as pool:
        futures = [pool.submit(run_in_worker, spec, str(run_dir), tensorboard) for spec in pending]
        try:
            for future in concurrent.futures.as_completed(futures):
                future.result()
                bar.update(1)
        except BaseException:
            for future in futures:
                future.cancel()
            raise


@contextlib.contextmanager
def ray_session(workers: int, address: str | None):
    """Ray, started for the block (a local Ray of ``workers`` CPUs, or the cluster at
    ``address``) unless it already runs; a worker's `SavmarlError` comes back as one."""
    try:
        import ray
    except ImportError:
        raise SavmarlError(
            "--backend ray needs Ray: pip install 'savmarl[ray]' (or use --backend local)"
        ) from None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        yield ray
    except ray.exceptions.RayTaskError as error:
        cause = getattr(error, "cause", None)
        if isinstance(cause, SavmarlError):
            raise SavmarlError(str(cause)) from None
        raise
    finally:
        if started:
            ray.shutdown()


def _run_ray(
    pending: list[RunSpec],
    run_dir: Path,
    workers: int,
    address: str | None,
    bar,
    tensorboard: bool = True,
) -> None:
    with ray_session(workers, address) as ray:
        task = ray.remote(num_cpus=1, max_retries=0)(run_in_worker)
        waiting = [task.remote(spec, str(run_dir), tensorboard) for spec in pending]
        while waiting:
            finished, waiting = ray.wait(waiting, num_returns=1)
            ray.get(finished[0])
            bar.update(1)


class _NoBar:
    """Stands in for a tqdm bar when progress is off."""

    n = 0

    def update(self, count: int = 1) -> None:
        pass

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(progress: bool, *, total: int, initial: int, desc: str, leave: bool = True):
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit="run" if leave else "week",
        leave=leave,
        file=sys.stderr,
        dynamic_ncols=True,
    )

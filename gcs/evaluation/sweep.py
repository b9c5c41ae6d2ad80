"""Scenario sweeps as tasks on Dask distributed: a local cluster by default, any cluster by address.

:func:`run_tasks` maps a module-level function over picklable tasks and returns the results in
task order.  Without ``address`` it starts a :class:`distributed.LocalCluster` of ``workers``
single-threaded worker *processes* on 127.0.0.1 (the evaluation is pure Python, so threads would
share one GIL); with ``address`` (``tcp://host:port`` of a running ``dask scheduler``, or a
scheduler file) the same tasks go to that cluster's workers, on as many machines as it has.
:class:`SpawnedCluster` starts a scheduler and worker processes with Dask's own command-line
tools (``dask scheduler``, ``dask worker``) on loopback, the way a multi-node cluster is started
by hand, so a bench can prove the address path runs unchanged.

Dask is an optional dependency (the ``sweep`` extra; the ``test`` extra includes it).
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def run_tasks(fn: Callable[[T], R], tasks: Sequence[T], *, workers: int = 2,
              address: str | None = None,
              progress: Callable[[int, int, R], None] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]`` on Dask workers (see the module doc), in task order."""
    dd = _distributed()
    Client, LocalCluster, as_completed = dd.Client, dd.LocalCluster, dd.as_completed
    if workers < 1:
        raise ValueError("workers must be at least 1.")
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    elif address.endswith(".json"):
        client = Client(scheduler_file=address)
    else:
        client = Client(address)
    try:
        futures = client.map(fn, list(tasks), pure=False)
        where = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        for done, fut in enumerate(as_completed(futures), 1):
            out[where[fut.key]] = result = fut.result()
            if progress is not None:
                progress(done, len(futures), result)
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _distributed() -> Any:
    """The ``distributed`` module (untyped, so held as ``Any``)."""
    try:
        return importlib.import_module("distributed")
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        raise RuntimeError("Dask distributed is not installed: pip install "
                           "'convoy-gcs[sweep]'.") from exc


def worker_count(address: str) -> int:
    Client = _distributed().Client
    client = (Client(scheduler_file=address) if address.endswith(".json") else Client(address))
    try:
        return len(client.scheduler_info()["workers"])
    finally:
        client.close()


class SpawnedCluster:
    """A scheduler and ``workers`` worker processes (one thread each) started as separate
    processes on 127.0.0.1 by Dask's command-line tools; ``address`` is the scheduler's."""

    def __init__(self, workers: int, timeout_s: float = 60.0) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="gcs-dask-")
        sched_file = Path(self._dir.name) / "scheduler.json"
        env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
        cli = [sys.executable, "-m"]
        self._procs = [subprocess.Popen(
            [*cli, "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        deadline = time.monotonic() + timeout_s
        while not sched_file.exists():
            if time.monotonic() > deadline or self._procs[0].poll() is not None:
                self.close()
                raise RuntimeError("the Dask scheduler did not start.")
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, but give it a beat
        self.address = str(json.loads(sched_file.read_text())["address"])
        for _ in range(workers):
            self._procs.append(subprocess.Popen(
                [*cli, "distributed.cli.dask_worker", self.address, "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        while worker_count(self.address) < workers:
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"{workers} Dask workers did not join in {timeout_s:g} s.")
            time.sleep(0.3)

    def close(self) -> None:
        for p in reversed(self._procs):
            if p.poll() is None:
                p.terminate()
        for p in self._procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        self._dir.cleanup()

    def __enter__(self) -> SpawnedCluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Where per-trajectory jobs run: local processes or a Dask cluster, both as ``concurrent.futures``.

An executor is named by a string (``--executor`` on the command line, ``cfg.simfall.executor`` and
``cfg.physics.executor`` in the config):

- ``local`` (default): ``workers`` spawned processes (``ProcessPoolExecutor``), or the calling
  process itself when ``workers`` is 1;
- ``dask://HOST:PORT``: the workers of a running Dask distributed scheduler
  (``distributed.Client(...).get_executor()``), e.g. started with ``dask scheduler --port 8786`` on one
  machine and ``dask worker tcp://HOST:8786 --nthreads 1`` on each of the others.

Jobs write their own results atomically (``paths.atomic_path``: temporary file, then rename) into the
stage folder, so a worker lost in the middle of a job leaves nothing half-written, every job finished
before it stays, and :func:`run_jobs` submits the lost job again (Dask also reschedules it itself).
Jobs must be pure functions of their arguments, so where a job runs never changes what it writes:
``tests/test_executors.py`` checks that a Dask cluster writes the same contacts files (all but the job's
own timing fields, ``cpu_s`` and ``sim_wall_s``, which differ between any two runs) and labels as local
processes, byte for byte.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import re
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

from .errors import PharlError

LOCAL = "local"
DASK_PREFIX = "dask://"
CONNECT_TIMEOUT_S = 10.0   # PHARL_DASK_TIMEOUT_S overrides
_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:]+\]):(?P<port>\d{1,5})$")


class ExecutorError(PharlError, RuntimeError):
    """An executor string is malformed or its scheduler cannot be reached; the message names it."""


def parse_executor(spec: str | None) -> tuple[str, str | None]:
    """``"local"`` -> ``("local", None)``; ``"dask://HOST:PORT"`` -> ``("dask", "tcp://HOST:PORT")``."""
    spec = (spec or LOCAL).strip()
    if spec == LOCAL:
        return LOCAL, None
    if spec.startswith(DASK_PREFIX):
        m = _HOST_PORT.match(spec[len(DASK_PREFIX):])
        if m and 0 < int(m["port"]) < 65536:
            return "dask", f"tcp://{m['host']}:{m['port']}"
    raise ExecutorError(f"executor {spec!r} is not understood: use 'local' or 'dask://HOST:PORT' "
                        f"(e.g. dask://scheduler.lab:8786)")


@contextmanager
def open_executor(spec: str | None, workers: int = 1, timeout_s: float | None = None):
    """Context manager yielding a ``concurrent.futures.Executor``, or ``None`` for in-process serial work
    (``local`` with one worker). An unreachable Dask scheduler raises :class:`ExecutorError` with its address."""
    kind, address = parse_executor(spec)
    if kind == LOCAL:
        if int(workers) <= 1:
            yield None
            return
        # spawn: every worker starts clean (own EGL context, no forked MuJoCo/torch state)
        with ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("spawn")) as ex:
            yield ex
        return
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - dask is in environment.lock
        raise ExecutorError(f"--executor {spec} needs the 'dask' and 'distributed' packages "
                            f"(pip install -r environment.lock)") from exc
    if timeout_s is None:
        timeout_s = float(os.environ.get("PHARL_DASK_TIMEOUT_S", CONNECT_TIMEOUT_S))
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(
            f"Dask scheduler at {address} is unreachable ({type(exc).__name__}: {exc}). Start one with "
            f"`dask scheduler --port {address.rsplit(':', 1)[1]}` and workers with `dask worker {address}`, "
            f"or use --executor local.") from exc
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()


def check_executor(spec: str | None) -> None:
    """Fail early: parse ``spec`` and, for Dask, connect once (raises :class:`ExecutorError`)."""
    if parse_executor(spec)[0] != LOCAL:
        with open_executor(spec):
            pass


def _is_lost_worker(exc: BaseException) -> bool:
    """The job did not fail: the process running it died (local pool broken, Dask worker killed)."""
    return isinstance(exc, BrokenProcessPool) or type(exc).__name__ in ("KilledWorker", "CommClosedError")


def run_jobs(fn: Callable, jobs: Iterable, executor: str | None = LOCAL, workers: int = 1,
             retries: int = 2) -> Iterator[tuple[int, object, BaseException | None]]:
    """Run ``fn(job)`` for every job; yield ``(job_index, result, None)`` as each finishes (any order), or
    ``(job_index, None, error)`` for a job that raised, or whose worker was lost ``retries + 1`` times.

    Jobs whose worker died are submitted again to a fresh executor (at most ``retries`` more rounds);
    the jobs that had finished are not rerun.
    """
    jobs = list(jobs)
    pending = list(range(len(jobs)))
    kind, _ = parse_executor(executor)
    for round_ in range(int(retries) + 1):
        if not pending:
            return
        lost: list[tuple[int, BaseException]] = []
        # one local job runs in this process, unless it is a redo (its worker died: keep it out of here)
        n = 1 if kind == LOCAL and len(pending) == 1 and round_ == 0 else max(1, int(workers))
        with open_executor(executor, n) as ex:
            if ex is None:   # serial, in this process
                for i in pending:
                    yield (i, *_call(fn, jobs[i]))
                return
            futs = {ex.submit(fn, jobs[i]): i for i in pending}
            for fut in as_completed(futs):
                i = futs[fut]
                try:
                    res = fut.result()
                except BaseException as exc:  # noqa: BLE001
                    if _is_lost_worker(exc) and round_ < retries:
                        lost.append((i, exc))
                        continue
                    yield i, None, exc
                    continue
                yield i, res, None
        pending = sorted(i for i, _ in lost)


def _call(fn: Callable, job) -> tuple[object, BaseException | None]:
    try:
        return fn(job), None
    except Exception as exc:  # noqa: BLE001
        return None, exc


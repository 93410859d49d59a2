"""Where extraction runs: here (``LocalExecutor``: in this process, or a pool of worker
processes) or on a Dask cluster (``DaskExecutor``), one task per recording.

Each task extracts one recording into its own shard (written under a temporary name and
renamed when complete, as ``extract_recording`` does) and returns its ``ExtractResult``;
the driver (``extract``) writes the index once, at the end. A recording that fails is
reported as a ``Failure`` while the others complete; on Dask a task that raises, or whose
worker dies, runs again first (``retries``). Dask is the optional ``dask`` extra.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from paad_data.config import ExtractConfig
from paad_data.errors import MissingExtraError, UsageError
from paad_data.extraction.pipeline import Progress, ProgressFn
from paad_data.extraction.remote import extract_any as extract_recording
from paad_data.extraction.shard import ExtractResult
from paad_data.storage.location import Location, basename, is_url, redact

log = logging.getLogger(__name__)

EXECUTORS = ("local", "dask")
DEFAULT_RETRIES = 1  # one retry: a recording is reported as failed after two attempts
CONNECT_TIMEOUT_S = 30
TASK_PREFIX = "paad-extract-"  # task keys: <prefix><slot>-<8 hex>-<recording file name>


@dataclass(frozen=True)
class Job:
    """One recording to extract: its slot in the results, its path, the shard it replaces."""

    slot: int
    path: Location  # a Path, or a recording's URL
    replaces: str | None


@dataclass(frozen=True)
class Failure:
    """A recording that failed on every attempt, with the last attempt's error."""

    recording: Location
    error: str
    exception: BaseException | None = None  # the error itself, where it ran here


@dataclass(frozen=True)
class ClusterStatus:
    """Progress across the cluster: recordings done and failed of the total, samples written."""

    total: int
    done: int = 0
    failed: int = 0
    samples: int = 0
    workers: int = 0


ClusterStatusFn = Callable[[ClusterStatus], None]


@dataclass(frozen=True)
class RunOutcome:
    """The results by slot of the recordings that completed, and the failures."""

    results: dict[int, ExtractResult]
    failures: list[Failure]


class Executor(Protocol):
    """Runs extraction jobs somewhere and returns what completed and what failed."""

    def run(
        self, jobs: Sequence[Job], dataset: Location, config: ExtractConfig,
        msg_dirs: tuple[Path, ...], progress: ProgressFn | None,
    ) -> RunOutcome: ...


def require_distributed() -> Any:
    """The ``distributed`` module, or MissingExtraError naming the extra to install."""
    try:
        import distributed
    except ImportError as err:
        raise MissingExtraError("dask", "dask") from err
    return distributed


def _extract_task(
    path: Location, dataset: Location, config: ExtractConfig, *, msg_dirs: tuple[Path, ...],
    replaces: str | None, topic: str | None,
) -> ExtractResult:
    """One Dask task: one recording into its own shard; progress goes out as worker events."""
    progress: ProgressFn | None = None
    if topic is not None:
        from distributed import get_worker

        worker = get_worker()

        def progress(status: Progress) -> None:
            worker.log_event(topic, dataclasses.asdict(status))

    return extract_recording(path, dataset, config, msg_dirs, progress=progress,
                             replaces=replaces, helper_process=False)  # a core per worker


def _error_text(err: BaseException, *, retries: int = 0) -> str:
    """A failure's text, every URL in it without its query (a signed URL's secret)."""
    from paad_data.storage.fs import scrub

    if type(err).__name__ == "KilledWorker":
        return scrub(f"its worker died on each of {retries + 1} attempts ({err})")
    return scrub(f"{type(err).__name__}: {err}")


class LocalExecutor:
    """Extraction on this machine: the recordings one after the other in this process
    (``workers`` 1, or one recording), else in a pool of ``workers`` spawned processes
    (default: one per core), each running one recording at a time."""

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise UsageError(f"workers {workers}: must be 1 or more")
        self.workers = workers

    def run(
        self, jobs: Sequence[Job], dataset: Location, config: ExtractConfig,
        msg_dirs: tuple[Path, ...], progress: ProgressFn | None,
    ) -> RunOutcome:
        """Every job, in order or in the pool; a failure does not stop the others."""
        n_workers = min(self.workers or os.cpu_count() or 1, len(jobs))
        results: dict[int, ExtractResult] = {}
        errors: list[tuple[Job, Exception]] = []
        if n_workers <= 1:
            for job in jobs:
                try:
                    results[job.slot] = extract_recording(
                        job.path, dataset, config, msg_dirs, progress=progress,
                        replaces=job.replaces)
                except Exception as err:  # reported with the others once they are done
                    errors.append((job, err))
        else:
            for job, outcome in _run_pool(jobs, dataset, config, msg_dirs=msg_dirs,
                                          n_workers=n_workers, progress=progress):
                if isinstance(outcome, Exception):
                    errors.append((job, outcome))
                else:
                    results[job.slot] = outcome
        failures = []
        for job, error in errors:
            failures.append(Failure(shown(job.path), _error_text(error), error))
            # Reported in the run's IncompleteRunError (the command lists each): not logged
            # above DEBUG, or the command would print each failure twice more.
            log.debug("%s: failed: %s", shown(job.path), failures[-1].error, exc_info=error)
        return RunOutcome(results, failures)


def _pool_task(args: tuple[Location, Location, ExtractConfig, tuple[Path, ...], str | None,
                          Any]
               ) -> ExtractResult:
    path, dataset, config, msg_dirs, replaces, queue = args
    progress = queue.put if queue is not None else None
    return extract_recording(  # one recording per core already: no helper process
        path, dataset, config, msg_dirs, progress=progress, replaces=replaces,
        helper_process=False,
    )


def _run_pool(
    jobs: Sequence[Job], dataset: Location, config: ExtractConfig, *,
    msg_dirs: tuple[Path, ...], n_workers: int, progress: ProgressFn | None,
) -> list[tuple[Job, ExtractResult | Exception]]:
    """Each job's result or error, from ``n_workers`` spawned processes."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    manager = ctx.Manager() if progress is not None else None
    queue = manager.Queue() if manager is not None else None
    stop = threading.Event()

    def drain() -> None:
        while queue is not None and progress is not None and not stop.is_set():
            try:
                item: Progress = queue.get(timeout=0.1)
            except Exception:  # noqa: S112 - the queue's Empty; poll again
                continue
            progress(item)

    drainer = threading.Thread(target=drain, daemon=True)
    drainer.start()
    outcomes: list[tuple[Job, ExtractResult | Exception]] = []
    try:
        with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
            futures = [(job, pool.submit(_pool_task, (job.path, dataset, config, msg_dirs,
                                                      job.replaces, queue)))
                       for job in jobs]
            for job, future in futures:
                try:
                    outcomes.append((job, future.result()))
                except Exception as err:  # the worker's error, or its death (BrokenProcessPool)
                    outcomes.append((job, err))
    finally:
        stop.set()
        drainer.join()
        if manager is not None:
            manager.shutdown()
    return outcomes


class DaskExecutor:
    """Extraction on a Dask cluster: the scheduler at ``scheduler``, or a LocalCluster.

    Without ``scheduler``, a LocalCluster of ``workers`` single-threaded worker processes
    (default: one per core) starts on 127.0.0.1 for the run and stops after it. Every
    worker must see ``dataset`` and the recordings at the same paths (a shared filesystem).
    """

    def __init__(
        self, scheduler: str | None = None, *, workers: int | None = None,
        retries: int = DEFAULT_RETRIES, on_status: ClusterStatusFn | None = None,
    ) -> None:
        if scheduler is not None and workers is not None:
            raise UsageError(f"--workers {workers} with --scheduler {scheduler}: a running "
                             "scheduler has its own workers; drop --workers")
        if retries < 0:
            raise UsageError(f"retries {retries}: must be 0 or more")
        self.scheduler = scheduler
        self.workers = workers
        self.retries = retries
        self.on_status = on_status
        require_distributed()

    def run(
        self, jobs: Sequence[Job], dataset: Location, config: ExtractConfig,
        msg_dirs: tuple[Path, ...], progress: ProgressFn | None,
    ) -> RunOutcome:
        """Submit one task per job, gather as they complete; failures do not stop the rest."""
        if not jobs:
            return RunOutcome({}, [])
        import dask

        distributed = require_distributed()
        # The scheduler counts a worker's death against a task like an exception: after
        # ``retries`` deaths more, the task is reported (KilledWorker) instead of rerun.
        with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}):
            cluster = self._local_cluster(distributed, len(jobs))
        try:
            client = self._client(distributed, cluster)
            try:
                return self._gather(client, distributed, jobs, dataset, config,
                                    msg_dirs=msg_dirs, progress=progress)
            finally:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def _local_cluster(self, distributed: Any, n_jobs: int) -> Any:
        if self.scheduler is not None:
            return None
        n = min(self.workers or os.cpu_count() or 1, n_jobs)
        log.info("starting a LocalCluster of %d worker process(es) on 127.0.0.1", n)
        return distributed.LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, silence_logs=logging.WARNING,
        )

    def _client(self, distributed: Any, cluster: Any) -> Any:
        address = cluster if cluster is not None else self.scheduler
        try:
            return distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as err:
            raise UsageError(f"--scheduler {self.scheduler}: no Dask scheduler answered "
                             f"({err}); start one with `dask scheduler` or fix the address"
                             ) from err

    def _gather(
        self, client: Any, distributed: Any, jobs: Sequence[Job], dataset: Location,
        config: ExtractConfig, *, msg_dirs: tuple[Path, ...], progress: ProgressFn | None,
    ) -> RunOutcome:
        topic = None
        if progress is not None:
            topic = f"paad-extract-{uuid.uuid4().hex}"
            client.subscribe_topic(topic, _relay(progress))
        dataset = _absolute(dataset)
        futures = {}
        for job in jobs:
            future = client.submit(
                _extract_task, _absolute(job.path), dataset, config, msg_dirs=msg_dirs,
                replaces=job.replaces, topic=topic, retries=self.retries, pure=False,
                key=f"{TASK_PREFIX}{job.slot}-{uuid.uuid4().hex[:8]}-{_name(job.path)}",
            )
            futures[future.key] = (job, future)
        results: dict[int, ExtractResult] = {}
        failures: dict[int, Failure] = {}
        status = ClusterStatus(total=len(jobs), workers=_n_workers(client))
        self._show(status)
        for future in distributed.as_completed([f for _, f in futures.values()]):
            job = futures[future.key][0]
            if future.status == "finished":
                result = future.result()
                results[job.slot] = result
                status = dataclasses.replace(status, done=status.done + 1,
                                             samples=status.samples + result.n_samples)
            else:
                err = _exception(future)
                failures[job.slot] = Failure(shown(job.path),
                                             _error_text(err, retries=self.retries))
                log.debug("%s: failed: %s", shown(job.path), failures[job.slot].error)
                status = dataclasses.replace(status, failed=status.failed + 1)
            self._show(dataclasses.replace(status, workers=_n_workers(client)))
        if topic is not None:
            client.unsubscribe_topic(topic)
        return RunOutcome(results, [failures[s] for s in sorted(failures)])

    def _show(self, status: ClusterStatus) -> None:
        if self.on_status is not None:
            self.on_status(status)


_PROGRESS_FIELDS = tuple(f.name for f in dataclasses.fields(Progress))


def _relay(progress: ProgressFn) -> Callable[[tuple[float, dict[str, Any]]], None]:
    """A topic handler: the worker's event (``(time, msg)``, msg with extra keys) as Progress."""

    def handle(event: tuple[float, dict[str, Any]]) -> None:
        msg = event[1]
        try:
            progress(Progress(**{k: msg[k] for k in _PROGRESS_FIELDS if k in msg}))
        except Exception:  # a progress display must never fail the run
            log.debug("progress event %r not shown", msg, exc_info=True)

    return handle


def _absolute(location: Location) -> Location:
    """A local path made absolute (workers have their own working folder); a URL as is."""
    return location if is_url(location) else Path(location).resolve()


def shown(location: Location) -> Location:
    """A location as results and messages name it: a URL without user, password or query
    (a signed URL's signature is a secret)."""
    return redact(str(location)) if is_url(location) else location


def _name(location: Location) -> str:
    return basename(location) if isinstance(location, str) else location.name


def _exception(future: Any) -> BaseException:
    try:
        err: BaseException = future.exception()
    except BaseException as cancelled:  # a cancelled future raises instead
        return cancelled
    return err


def _n_workers(client: Any) -> int:
    try:
        return len(client.nthreads())
    except Exception:  # a status line must never fail the run
        return 0


def executor_for(name: str, workers: int | None = None, scheduler: str | None = None,
                 on_status: ClusterStatusFn | None = None) -> Executor | None:
    """The executor ``extract --executor NAME`` runs on: None for "local" (extract's own
    process pool of ``workers``), else a ``DaskExecutor`` for the scheduler at
    ``scheduler`` (or a LocalCluster of ``workers``), reporting to ``on_status``."""
    if name not in EXECUTORS:
        raise UsageError(f"--executor {name}: use one of {', '.join(EXECUTORS)}")
    if name == "local":
        if scheduler is not None:
            raise UsageError(f"--scheduler {scheduler}: only with --executor dask")
        return None
    if not logging.getLogger().isEnabledFor(logging.DEBUG):
        # Dask logs every worker's start and stop at INFO; --verbose shows them.
        logging.getLogger("distributed").setLevel(logging.WARNING)
    return DaskExecutor(scheduler, workers=workers, on_status=on_status)

"""Where a sweep's batches run: this process, local worker processes (``--jobs N``), or a Dask cluster.

:func:`open_pool` gives one object with two calls, whatever runs the work:
``as_completed(fn, items)`` yields ``(index, result)`` as each item finishes
(the study runner records each batch as it comes), ``map(fn, items)`` the
results in order (delay margins, tune). The caller alone writes files: the
workers only compute, so a journal and results.csv are written by one
process, atomically, as with local workers.

``--cluster ADDRESS``: ``tcp://host:8786`` is a running Dask scheduler
(``dask scheduler`` on one machine, ``dask worker tcp://host:8786
--nworkers N --nthreads 1`` on each worker machine, the package installed
on every one of them); ``local:N`` starts a local cluster of N single-thread
worker processes (bound to 127.0.0.1) for the sweep, forked from a
forkserver that has imported Dask, numpy and the engine once, with the
settings of :data:`LOCAL_CONFIG` (no profiler, glibc's own malloc
thresholds, health checks every second). A task whose worker dies is given
to another worker by the scheduler (and a local cluster's worker is
restarted), so a killed worker costs only the batches it held, which run
again; nothing is recorded twice (the journal keys runs by id).
``dask[distributed]`` is an optional extra (``pip install
'mixed_coord[cluster]'``).
"""

from __future__ import annotations

import logging
import re
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as _cf_completed

from ..core.errors import ConfigError, quote

#: how long a client waits for a scheduler before the address is reported unreachable
CONNECT_TIMEOUT_S = 10.0
_LOCAL = re.compile(r"local:(\d+)")
_ADDRESS = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(:\d+)?")


def check_cluster(address: str, field: str = "--cluster") -> str:
    """Validate a ``--cluster`` value (its form, not whether a scheduler answers)."""
    m = _LOCAL.fullmatch(address)
    if m:
        n = int(m.group(1))
        if not 1 <= n <= 256:
            raise ConfigError(field, address, "local:N starts N worker processes, 1 <= N <= 256")
        return address
    if not _ADDRESS.fullmatch(address):
        raise ConfigError(
            field,
            address,
            "must be a Dask scheduler address such as tcp://scheduler:8786, or "
            "local:N to start a local cluster of N worker processes",
        )
    return address


#: Dask settings of a local cluster (``local:N``), a compute pool for one sweep with no dashboard: the workers' own
#: background work kept to what a sweep needs (measured, docs/studies.md "Sweeps on a cluster").
LOCAL_CONFIG = {
    # glibc's default malloc thresholds, as local worker processes have: Dask's MALLOC_TRIM_THRESHOLD_=65536 also
    # fixes the mmap threshold, so every large temporary array of a batch is a fresh mmap and its page faults
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # the statistical profiler feeds the dashboard: a thread sampling every worker each 10 ms, taking the GIL
    "distributed.worker.profile.enabled": False,
    # health checks every second, not every 20 ms (event-loop tick) or 100 ms (memory monitor)
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: what a local cluster's workers import once, in the forkserver they are forked from
PRELOAD = ["distributed", "numpy", "mixed_coord.study.runner", "mixed_coord.sim.engines", "mixed_coord.sim.batched"]


def _local_settings():
    """The Dask settings of a local cluster (:data:`LOCAL_CONFIG`, and workers forked from a forkserver that has
    imported :data:`PRELOAD` once, where there is one; spawned elsewhere, each importing them itself), applied
    until the returned context is exited."""
    import multiprocessing as mp

    import dask

    forkserver = "forkserver" in mp.get_all_start_methods()
    settings = dask.config.set(
        {**LOCAL_CONFIG, **({"distributed.worker.multiprocessing-method": "forkserver"} if forkserver else {})}
    )
    if forkserver:
        try:
            from distributed.utils import get_mp_context
        except ImportError:  # a Dask without it forks from a forkserver with its own preloads
            return settings
        get_mp_context().set_forkserver_preload(PRELOAD)  # after Dask's own, which it sets once
    return settings


class _Serial:
    workers = 1
    ships = False  # the items stay in this process: nothing is pickled

    def as_completed(self, fn, items):
        for i, it in enumerate(items):
            yield i, fn(it)

    def map(self, fn, items):
        return [fn(it) for it in items]

    def close(self):
        pass


class _Processes:
    ships = True

    def __init__(self, jobs: int):
        import multiprocessing as mp

        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)
        self.workers = jobs

    def as_completed(self, fn, items):
        futs = {self.pool.submit(fn, it): i for i, it in enumerate(items)}
        for f in _cf_completed(futs):
            yield futs[f], f.result()

    def map(self, fn, items):
        return list(self.pool.map(fn, items))

    def close(self):
        self.pool.shutdown(cancel_futures=True)


class _Dask:
    ships = True

    def __init__(self, address: str):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError(
                "--cluster",
                address,
                "needs the optional 'cluster' extra (pip install "
                "'mixed_coord[cluster]', which installs dask[distributed])",
            ) from None
        self.cluster = self._settings = None
        m = _LOCAL.fullmatch(address)
        try:
            if m:
                # held while the cluster runs: a worker that dies is restarted with the same settings
                self._settings = _local_settings()
                # silence_logs: the workers' own log lines (a heartbeat that fails while the cluster shuts
                # down) are not the user's business; failures reach the client as exceptions
                self.cluster = LocalCluster(
                    n_workers=int(m.group(1)),
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    # the scheduler's HTTP server (health routes, no dashboard without bokeh) on a free loopback
                    # port: its default, 8787, may be another cluster's
                    dashboard_address="127.0.0.1:0",
                    silence_logs=logging.CRITICAL,
                )
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=CONNECT_TIMEOUT_S)
        except BaseException as exc:
            self._release()
            if not isinstance(exc, (OSError, TimeoutError)):
                raise
            raise ConfigError(
                "--cluster",
                address,
                f"no Dask scheduler answered at {quote(address)} within "
                f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}); start one with `dask scheduler` "
                "and workers with `dask worker ADDRESS`, or use local:N",
            ) from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def as_completed(self, fn, items):
        from distributed import as_completed

        futs = [self.client.submit(fn, it, pure=False) for it in items]
        index = {f.key: i for i, f in enumerate(futs)}
        for f in as_completed(futs):
            yield index[f.key], f.result()

    def map(self, fn, items):
        futs = [self.client.submit(fn, it, pure=False) for it in items]
        return self.client.gather(futs)

    def close(self):
        try:
            self.client.close()
        finally:
            self._release()

    def _release(self):
        try:
            if self.cluster is not None:
                self.cluster.close()
        finally:
            if self._settings is not None:
                self._settings.__exit__(None, None, None)
                self._settings = None


class Pool:
    """A context manager around the backend chosen by :func:`open_pool`."""

    def __init__(self, backend):
        self._b = backend

    @property
    def workers(self) -> int:
        return self._b.workers

    @property
    def ships(self) -> bool:
        """Whether the items are pickled to other processes (rather than called on here)."""
        return self._b.ships

    def as_completed(self, fn, items):
        """Yield ``(index, fn(items[index]))`` as each finishes."""
        return self._b.as_completed(fn, list(items))

    def map(self, fn, items) -> list:
        """``[fn(x) for x in items]``, computed by the workers."""
        return list(self._b.map(fn, list(items)))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._b.close()
        return False


def open_pool(jobs: int = 1, cluster: str | None = None) -> Pool:
    """This process (jobs 1, no cluster), ``jobs`` local worker processes, or the Dask cluster ``cluster``."""
    if cluster:
        return Pool(_Dask(check_cluster(cluster)))
    if jobs > 1:
        return Pool(_Processes(jobs))
    return Pool(_Serial())

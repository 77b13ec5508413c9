"""Dask (``dask.distributed``) back end of the sweeps: the optional extra ``rig[distributed]``.

``scheduler="local"`` starts a ``LocalCluster`` bound to 127.0.0.1 (no dashboard), ``processes`` workers
(one thread each) and closes it afterwards; ``tcp://HOST:PORT`` connects to an existing scheduler. Chunks
are submitted as futures and gathered in submission order, so the result equals the serial run.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Sequence
from typing import Any

from rig.errors import ConfigError, RigError


def available() -> bool:
    """Whether dask.distributed is installed (found, not imported: importing it costs 0.7 s)."""
    return importlib.util.find_spec("distributed") is not None


def _one_thread(func: Callable[..., Any], *args: Any) -> Any:
    """``func(*args)`` on a worker with one BLAS/OpenMP thread: the workers share the cores
    (:func:`rig.core.procs.one_thread_each`)."""
    from rig.core.procs import one_thread_each

    with one_thread_each():
        return func(*args)


def map_chunks(
    func: Callable[..., Any],
    arg_sets: Sequence[tuple[Any, ...]],
    *,
    sizes: Sequence[int],
    scheduler: str,
    workers: int = 2,
    processes: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[Any], str]:
    """``[func(*args) for args in arg_sets]`` on Dask; returns the results and where they ran."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(
            "--scheduler/--parallel dask: dask.distributed is not installed (pip install 'rig[distributed]')"
        ) from None
    cluster = None
    if scheduler == "local":
        if workers < 1:
            raise ConfigError(f"--workers: must be >= 1, got {workers}")
        cluster = LocalCluster(
            host="127.0.0.1",
            n_workers=workers,
            threads_per_worker=1,
            processes=processes,
            protocol="tcp://",
            dashboard_address=None,
        )
        client = Client(cluster)
        where = f"dask local ({workers} {'processes' if processes else 'threads'})"
    elif scheduler.startswith("tcp://"):
        try:
            client = Client(scheduler, timeout=10)
        except OSError as err:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect: {err}") from None
        where = f"dask {scheduler}"
    else:
        raise ConfigError(f"--scheduler: expected tcp://HOST:PORT, got {scheduler!r}")
    try:
        futures = [client.submit(_one_thread, func, *args, pure=False) for args in arg_sets]
        index = {f.key: i for i, f in enumerate(futures)}
        total, done = sum(sizes), 0
        for fut in as_completed(futures):
            if fut.status == "error":
                err = fut.exception()
                if isinstance(err, RigError):
                    raise err
                raise ConfigError(f"sweep task failed on a Dask worker: {type(err).__name__}: {err}")
            done += sizes[index[fut.key]]
            if progress:
                progress(done, total)
        return [f.result() for f in futures], where
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

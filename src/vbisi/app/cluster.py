"""The Dask cluster a batch runs on: a local one (worker processes on 127.0.0.1) or a running
scheduler (:func:`vbisi.app.batch.run_batch`, ``vbisi batch --scheduler``).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from vbisi.errors import InputError

__all__ = ["CONNECT_TIMEOUT_S", "RunMap", "dask_client", "default_workers", "local_cluster"]

#: Seconds to wait for a scheduler to answer, and for its workers to join.
CONNECT_TIMEOUT_S = 30.0


def default_workers() -> int:
    """The cores this process may use (the default number of local workers)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def local_cluster(n_workers: int | None = None) -> Iterator[Any]:
    """A :class:`dask.distributed.LocalCluster` as :func:`vbisi.app.batch.run_batch` starts it.

    ``n_workers`` single-threaded worker processes (default :func:`default_workers`), every
    server on 127.0.0.1, no dashboard (the scheduler's HTTP endpoint on a free loopback port),
    Dask's logging at ERROR.

    Notes
    -----
    Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` in the workers' environment (and its
    own) by default. Setting it switches off glibc's dynamic mmap threshold, so every array
    above 128 KiB is mapped and unmapped again: it made an identification cost 1.5x the CPU
    time of the same identification in a plain process. The cluster is started without it
    (a value the user has set in the environment is still passed on), and without the
    workers' statistical profiler (a thread sampling the task's stack every 10 ms), which cost
    another few per cent.
    """
    import dask
    from dask.distributed import LocalCluster

    with (
        dask.config.set(
            {
                "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                "distributed.worker.profile.enabled": False,
            }
        ),
        LocalCluster(
            n_workers=n_workers or default_workers(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        ) as cluster,
    ):
        yield cluster


@contextlib.contextmanager
def dask_client(scheduler: str | None, n_workers: int | None) -> Iterator[Any]:
    """A :class:`dask.distributed.Client` for a batch: on a :func:`local_cluster` of
    ``n_workers`` (``scheduler`` None), else on the running scheduler at ``scheduler``, once
    ``n_workers`` (default 1) workers have joined.

    Raises
    ------
    InputError
        The scheduler cannot be reached, or has too few workers after
        :data:`CONNECT_TIMEOUT_S` (field ``--scheduler``).
    """
    from dask.distributed import Client

    if scheduler is None:
        with local_cluster(n_workers) as cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(
            f"cannot connect to a Dask scheduler ({exc.__class__.__name__}: {exc})",
            source=scheduler,
            field="--scheduler",
        ) from None
    with client:
        try:
            client.wait_for_workers(n_workers or 1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError):
            raise InputError(
                f"the scheduler has fewer than {n_workers or 1} worker(s) after {CONNECT_TIMEOUT_S:g} s",
                source=scheduler,
                field="--scheduler",
            ) from None
        yield client


class RunMap:
    """A Dask client as a joint fit's executor (:attr:`vbisi.inverse.joint.JointObjective.executor`).

    ``scatter`` sends each crossing's work to the workers once (spread over them, not to every
    worker), ``map`` runs one task per crossing on them and returns the results in order: each
    Jacobian's per-crossing blocks are computed on the cluster, the rest of the fit here.

    Parameters
    ----------
    client : dask.distributed.Client
        A client of the cluster (in a task of the cluster itself, a
        :func:`dask.distributed.worker_client`'s).
    """

    def __init__(self, client: Any):
        self.client = client

    def scatter(self, items: list) -> list:
        return self.client.scatter(list(items), hash=False)

    def map(self, fn, *iterables) -> list:
        futures = self.client.map(fn, *iterables, pure=False)
        return self.client.gather(futures)

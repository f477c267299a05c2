"""Batches of crossings identified in parallel on a Dask cluster (an edge module).

:func:`run_batch` identifies every run of a list as one Dask task and writes each run's
``result.json``, ``road.csv`` and ``bridge.csv`` into ``DIR/<run stem>/`` as soon as that run is
done, then ``DIR/summary.csv`` and ``DIR/summary.json`` over all runs; with ``joint=True`` also
``DIR/joint/`` (:mod:`vbisi.inverse.joint`: one identification of the shared bridge from all runs).

Who does what
-------------
- The **client** (the process calling :func:`run_batch`) submits the runs and writes every
  output file: results are written by the client, atomically (:mod:`vbisi.io.files`),
  ``result.json`` last. With a remote scheduler (``scheduler="tcp://host:8786"``) or a joint
  run, the client also reads each run CSV and sends the arrays, so workers need no access to
  the input or output folders (no shared file system; they need vbisi installed).
- A **worker** reads its run (on the local cluster, where it shares the file system), builds
  the run's objective and identifies it: one task per run, one thread per worker; the
  optimizer's own ``workers`` setting is forced to 1 inside a task, since the parallelism is
  across runs.

Resuming
--------
``DIR/<stem>/result.json`` marks a finished run and records, under ``"hashes"``, the SHA-256 of
the run file's bytes (``"run"``) and of the resolved identification configuration
(``"config"``, :func:`config_hash`). A rerun reuses a result (status as recorded, marked
``resumed``) only when both hashes match the inputs given now; a result whose run file or
configuration has changed since (or that has no hashes) is *stale*: its marker is removed and
the run identified again, and the summary counts it (``stale``). So a batch stopped by a crash,
a killed worker or Ctrl-C is finished by running the same command again, each result present
once. A failed run leaves no ``result.json`` and is retried by a rerun. The run hash a result
records is taken by the process that parses the run, around its read (:func:`read_hashed`): a
file replaced during the batch cannot leave a result stamped with another file's hash.

Confinement and concurrency
---------------------------
Result folders are children of ``DIR`` (:func:`safe_stem`), no output may be one of the inputs,
and the batch holds ``DIR/.vbisi.lock`` (:func:`out_dir_lock`) throughout: a second batch on the
same folder is refused at once. Only vbisi's own temporaries are cleaned
(:func:`vbisi.io.files.is_own_temporary`). ``DIR/joint/`` is reused
only when it was computed from the same runs (same stems and run hashes) and configuration.

Exit status (:attr:`BatchSummary.exit_status`): 0 when every run (and the joint run) has a
result (ok or not converged), 3 when some failed and at least one has a result, 2 when none
has a result (or for bad input before any work).

Failures
--------
A run that cannot be read (missing file, bad CSV), whose data do not fit the identification
file (:class:`~vbisi.errors.InputError`), or whose task fails on the worker is recorded as
``failed`` with its reason, and the batch goes on (when no run file given exists at all, a
mistyped path or a shell pattern that matched nothing, that is bad input before any work). A
run whose optimizer stopped before its convergence test (``converged: false`` in its
``result.json``, e.g. out of evaluations) is written and recorded as ``not_converged`` with
the optimizer's message.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io as _io
import json
import math
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.app.batch_out import (
    JOINT_STEM,
    RUN_OUTPUTS,
    clean_temporaries,
    config_hash,
    file_hash,
    out_dir_lock,
    read_hashed,
    safe_stem,
    unique_stems,
)
from vbisi.app.batch_summary import COMBINED_NOTE, verdict
from vbisi.app.cluster import dask_client, default_workers, local_cluster
from vbisi.base.text import printable
from vbisi.errors import ConvergenceError, InputError
from vbisi.io.config import IdentificationConfig, load_identification
from vbisi.io.files import (
    atomic_write_text,
    prepare_out_dir,
    read_json,
    refuse_overwriting_inputs,
    write_json,
)

__all__ = [
    "BatchSummary",
    "RunRecord",
    "config_hash",
    "default_workers",
    "file_hash",
    "local_cluster",
    "out_dir_lock",
    "read_hashed",
    "run_batch",
    "safe_stem",
]

STATUSES = ("ok", "not_converged", "failed")
CHUNKS_PER_WORKER = 4
"""Runs are sent to the workers in about this many tasks per worker."""


@dataclass(frozen=True)
class RunRecord:
    """One run of a batch, as in a row of ``summary.csv``.

    Attributes
    ----------
    stem : str
        The run file's name without its suffix; its results are in ``DIR/<stem>/``.
    path : str
        The run file.
    status : {"ok", "not_converged", "failed"}
    reason : str
        Why a run failed or did not converge ("" when ok).
    objective : float
        J at the identified parameters (NaN when failed).
    evaluations : int
        Objective evaluations used (0 when failed).
    wall_s : float
        Seconds the identification took on its worker (NaN when failed).
    cpu_s : float
        CPU seconds of the task's thread on its worker (NaN when failed or resumed); well below
        ``wall_s`` when the worker did not get a whole core.
    f1_hz : float
        First natural frequency of the identified bridge, Hz (NaN when failed).
    parameters : dict
        Identified parameters by name (empty when failed).
    resumed : bool
        True when the result was found from an earlier batch and not recomputed.
    verdict : str
        What the result's fit check says beside the optimizer's status
        (:func:`vbisi.app.batch_summary.verdict`): ``"ok"``, ``"misfit"``, ``"ambiguous"``,
        ``"misfit, ambiguous"``, ``"not converged"`` (and so on); "" when failed.
    """

    stem: str
    path: str
    status: str
    reason: str = ""
    objective: float = math.nan
    evaluations: int = 0
    wall_s: float = math.nan
    cpu_s: float = math.nan
    f1_hz: float = math.nan
    parameters: dict[str, float] = field(default_factory=dict)
    resumed: bool = False
    verdict: str = ""

    @classmethod
    def from_document(cls, stem: str, path: str, doc: dict[str, Any], *, resumed: bool = False) -> RunRecord:
        """The record of a ``result.json`` document (:func:`vbisi.app.workflows.result_document`)."""
        converged = bool(doc.get("converged", False))
        freqs = doc.get("bridge_frequencies_hz") or [math.nan]
        return cls(
            stem=stem,
            path=path,
            status="ok" if converged else "not_converged",
            reason="" if converged else str(doc.get("message", "")),
            objective=_float(doc.get("objective")),
            evaluations=int(doc.get("evaluations") or 0),
            wall_s=_float(doc.get("wall_s")),
            f1_hz=_float(freqs[0]),
            parameters={k: _float(v) for k, v in dict(doc.get("parameters") or {}).items()},
            resumed=resumed,
            verdict=verdict(doc)[0],
        )

    @property
    def has_estimate(self) -> bool:
        """Whether the run produced parameters (ok or not converged)."""
        return self.status != "failed"

    def to_dict(self) -> dict[str, Any]:
        """The record as plain values (for ``summary.json``)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class BatchSummary:
    """The outcome of :func:`run_batch`.

    Attributes
    ----------
    out_dir : Path
    runs : tuple of RunRecord
        One per run, in the order given.
    statistics : dict
        :func:`vbisi.inverse.joint.run_statistics` over the runs with an estimate (ok or not
        converged), with ``f1_hz`` (descriptive: its interval of the mean assumes independent
        runs, which runs sharing one prior are not; see ``combined``).
    joint : RunRecord or None
        The joint identification (stem ``"joint"``) when asked for.
    wall_s : float
        Seconds the batch took, cluster start included.
    scheduler : str
        Address of the scheduler used ("" when no task was needed).
    n_workers : int
        Workers the cluster had when the tasks were submitted (0 when none was needed).
    stale : int
        Results of an earlier batch found out of date (run file or configuration changed) and
        recomputed.
    combined : dict or None
        The runs combined under their one shared prior
        (:func:`vbisi.app.batch_summary.combined_estimate`: value, 95 % interval,
        ``prior_share``, ``determined`` and ``runs_informative`` of every parameter and derived
        quantity); None when no run has an uncertainty.
    """

    out_dir: Path
    runs: tuple[RunRecord, ...]
    statistics: dict[str, dict[str, Any]]
    joint: RunRecord | None
    wall_s: float
    scheduler: str = ""
    n_workers: int = 0
    stale: int = 0
    combined: dict[str, Any] | None = None

    def count(self, status: str) -> int:
        """Number of runs with ``status``."""
        return sum(r.status == status for r in self.runs)

    @property
    def exit_status(self) -> int:
        """0 every run (and the joint run) has a result; 3 some failed; 2 none has a result."""
        records = [*self.runs, *([self.joint] if self.joint is not None else [])]
        failed = sum(r.status == "failed" for r in records)
        if failed == 0:
            return 0
        return 2 if failed == len(records) else 3


def _joint_hashes(run_hashes: dict[str, str | None], cfg: str, directions=None) -> dict[str, Any]:
    """The joint result's stamp: its runs' hashes, the configuration's, and (where a run is
    driven the other way) the runs' directions, which the fit's frame depends on."""
    runs = {s: h for s, h in run_hashes.items()}
    combined = hashlib.sha256(json.dumps(runs, sort_keys=True).encode("utf-8")).hexdigest()
    out: dict[str, Any] = {"run": combined, "runs": runs, "config": cfg}
    if directions is not None and any(d != 1 for d in directions.values()):
        out["directions"] = dict(directions)
    return out


# ---------------------------------------------------------------------------------------------
# Tasks (run on the workers; module-level so that they pickle by reference)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Failed:
    """What a task returns for an expected failure (bad input, no convergence)."""

    reason: str


def _reason(exc: BaseException) -> str:
    return f"{exc.__class__.__name__}: {exc}"


@dataclasses.dataclass(frozen=True)
class _Written:
    """A run that the worker identified and wrote itself: its result.json document."""

    document: dict[str, Any]


def _identify_task(run, config: IdentificationConfig, write_to: tuple[Path, str, dict] | None = None):
    """Identify one run; with ``write_to = (folder, source, hashes)`` also write its files there.

    On a local cluster the workers share the file system, and writing there keeps the
    client, which competes with the workers for the cores, nearly idle.
    """
    import warnings

    import numba

    from vbisi.app.workflows import (
        identify_runs,
        read_measurement,
        result_document,
        write_identification,
    )

    # One core per worker: the batch's parallelism is across runs, so the compiled Jacobian's
    # own threads would only oversubscribe the cores the other workers use.
    numba.set_num_threads(1)
    cpu0 = time.thread_time()
    # a worker's stderr is the user's terminal: no RuntimeWarning there (as in vbisi.cli.commands.main)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            if isinstance(run, Path):
                from vbisi.app.checks import check_run_fits_known

                # the hash recorded is of the bytes this worker parsed, not the client's earlier look
                measurement, run_hash = read_hashed(run, read_measurement)
                if write_to is not None:
                    write_to = (write_to[0], write_to[1], {**write_to[2], "run": run_hash})
                check_run_fits_known(measurement, config, run)  # as `vbisi identify` does
            else:
                measurement = run
            result = identify_runs(measurement, config)
        except (InputError, ConvergenceError) as exc:  # a value, not a worker-logged task error
            return _Failed(_reason(exc))
    if write_to is None:
        return result, time.thread_time() - cpu0
    folder, source, hashes = write_to
    try:
        folder.mkdir(exist_ok=True)
        write_identification(folder, result, config, source, hashes)  # result.json last
    except (OSError, InputError) as exc:
        return _Failed(_reason(exc))
    return _Written(result_document(result, config, source, hashes)), time.thread_time() - cpu0


def _identify_chunk(runs: list, config: IdentificationConfig, write_to: list | None = None) -> list:
    """:func:`_identify_task` for each of a few runs (one Dask task)."""
    targets = write_to if write_to is not None else [None] * len(runs)
    return [_identify_task(run, config, w) for run, w in zip(runs, targets, strict=True)]


def _identify_joint_task(measurements: list, config: IdentificationConfig, directions=None, spread=False):
    """The joint fit as a task; ``spread``: its per-crossing Jacobian work on the cluster's
    workers too (a cluster named by ``--scheduler``), else all in this task."""
    import warnings

    cpu0 = time.thread_time()
    with warnings.catch_warnings(), np.errstate(all="ignore"):  # see _identify_task
        warnings.simplefilter("ignore", RuntimeWarning)
        if not spread:
            return _identify_joint(measurements, config, cpu0, directions)
        from dask.distributed import worker_client

        from vbisi.app.cluster import RunMap

        with worker_client() as client:
            return _identify_joint(measurements, config, cpu0, directions, RunMap(client))


def _identify_joint(measurements, config, cpu0, directions=None, executor=None):
    """The joint fit of the batch's runs; the optimizer rule of a joint fit (``[method]
    optimizer`` "multistart" or "differential-evolution" runs as "least-squares", said in the
    result's message) is :meth:`vbisi.inverse.options.IdentifyOptions.for_joint`'s."""
    from vbisi.app.workflows import identify_runs

    try:
        # each crossing with its own sidecar noise levels and its own free offset (as alone)
        result = identify_runs(measurements, config, directions=directions, executor=executor)
    except (InputError, ConvergenceError) as exc:
        return _Failed(_reason(exc))
    return result, time.thread_time() - cpu0


# ---------------------------------------------------------------------------------------------
# The batch
# ---------------------------------------------------------------------------------------------


def run_batch(
    run_paths: Sequence[str | Path],
    config: IdentificationConfig | str | Path,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    joint: bool = False,
    callback: Callable[[RunRecord, int, int], None] | None = None,
) -> BatchSummary:
    """Identify many runs in parallel, one Dask task each, resuming an earlier batch.

    Parameters
    ----------
    run_paths : sequence of path
        Run CSVs (as ``vbisi identify`` reads them). Their stems (file names without suffix)
        name the output folders and must differ.
    config : IdentificationConfig or path
        The identification settings (one file for every run: one vehicle, one bridge).
    out_dir : path
        Output folder, created if needed.
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``). By default an in-process
        :class:`dask.distributed.LocalCluster` is started on 127.0.0.1 (no dashboard), with
        ``n_workers`` single-threaded worker processes, and closed at the end.
    n_workers : int, optional
        Local worker processes (default: :func:`default_workers`); with ``scheduler``, the
        number of workers to wait for (default 1) before submitting.
    joint : bool
        Also identify the shared vehicle and bridge from all runs together
        (:func:`vbisi.inverse.joint.identify_joint`, one more task) into ``DIR/joint/``.
    callback : callable, optional
        ``callback(record, done, total)`` after each run (and the joint run) is finished,
        failed or found from an earlier batch; ``total`` counts the joint run.

    Returns
    -------
    BatchSummary

    Raises
    ------
    InputError
        No runs, two runs with the same stem, a bad identification file or ``n_workers``, an
        unusable output folder, or a scheduler that cannot be reached or has no worker; all
        before any identification. A bad run is not an error: it is recorded as failed.

    Notes
    -----
    Outputs: ``DIR/<stem>/{road.csv, bridge.csv, result.json}`` per run (written by the client
    as each task finishes, ``result.json`` last), ``DIR/summary.csv`` (one row per run: stem,
    status, objective, evaluations, wall_s, f1_hz, every parameter, ms, d2, cpu_s, resumed,
    reason),
    ``DIR/summary.json`` (the rows, the statistics, the counts, the configuration) and, with
    ``joint``, ``DIR/joint/{joint.json, road.csv, bridge.csv, result.json}``: the single-run
    keys (for the first run's vehicle, road and bridge) plus ``joint.json`` with the runs used
    and each run's objective. Summaries are written when every task is done: after an
    interruption, rerun to get them.
    """
    t0 = time.perf_counter()
    paths = [Path(p) for p in run_paths]
    _check_run_paths(paths)
    stems = unique_stems(paths)
    config_path = None if isinstance(config, IdentificationConfig) else Path(config)
    if not isinstance(config, IdentificationConfig):
        config = load_identification(config)
    if n_workers is not None and (isinstance(n_workers, bool) or n_workers < 1):
        raise InputError(f"must be >= 1, got {n_workers!r}", field="--workers")
    out = prepare_out_dir(out_dir)
    _check_outputs(out, stems, paths, config_path, joint)
    with out_dir_lock(out):
        return _run_locked(out, stems, paths, config, scheduler, n_workers, joint, callback, t0)


def _check_outputs(out: Path, stems: list[str], paths: list[Path], config_path, joint: bool) -> None:
    """Before any work: no output replaces an input, and no run folder leads out of ``out``."""
    outputs = [out / "summary.csv", out / "summary.json"]
    for stem in [*stems, *([JOINT_STEM] if joint else [])]:
        folder = out / stem
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise InputError(
                "is a symbolic link or not a folder: a batch writes only inside --out; remove it",
                source=printable(str(folder)),
                field="--out",
            )
        outputs += [folder / name for name in RUN_OUTPUTS]
    inputs = [(p, "a run file") for p in paths] + [(config_path, "--config")]
    refuse_overwriting_inputs(outputs, inputs)


def _run_locked(out, stems, paths, config, scheduler, n_workers, joint, callback, t0) -> BatchSummary:
    """:func:`run_batch` once it holds the output folder's lock."""
    b = _Batch(out, stems, paths, config, callback, len(paths) + int(joint))
    b.spread_joint = scheduler is not None  # a named cluster: the joint's per-crossing work on it too
    b.resume()
    todo = [(s, p) for s, p in zip(stems, paths, strict=True) if s not in b.records]
    b.read_measurements(todo, local=scheduler is None, joint=joint)
    if joint:
        b.resume_joint()
    submit = [(s, p) for s, p in todo if s in b.measurements]
    want_joint = joint and b.joint_record is None
    address, workers_seen = "", 0
    if submit or want_joint:
        with dask_client(scheduler, n_workers) as client:
            address = str(client.scheduler.address)
            workers_seen = len(client.scheduler_info(n_workers=-1).get("workers", {}))
            b.compute(client, submit, want_joint, workers_seen)

    runs = tuple(b.records[s] for s in stems)
    from vbisi.inverse.joint import run_statistics

    stats = run_statistics([_stat_row(r) for r in runs if r.has_estimate])
    combined = _combined(b.out, [r for r in runs if r.has_estimate], config)
    summary = BatchSummary(
        b.out, runs, stats, b.joint_record, time.perf_counter() - t0, address, workers_seen, b.stale, combined
    )
    _write_summaries(b.out, summary, config.known.names, config)
    return summary


def _combined(out: Path, records: list[RunRecord], config) -> dict[str, Any] | None:
    """The runs combined under their shared prior (:func:`~vbisi.app.batch_summary.combined_estimate`)."""
    from vbisi.app.batch_summary import combined_estimate

    docs = [d for d in (_finished(out / r.stem) for r in records) if d is not None]
    return combined_estimate(docs, config.prior, config.known) if docs else None


def _check_run_paths(paths: list[Path]) -> None:
    """No run at all, or none that exists (a mistyped path, a shell pattern that matched
    nothing): bad input before any work. One missing among others is that run's failure."""
    if not paths:
        raise InputError("no run files given", field="RUN")
    if not any(p.is_file() for p in paths):
        p = paths[0]
        what = "is a folder, expected a run CSV" if p.is_dir() else "file not found"
        if not p.exists() and any(c in str(p) for c in "*?["):
            what += " (a shell pattern that matched no file?)"
        more = f"; none of the {len(paths)} run files exists" if len(paths) > 1 else ""
        raise InputError(what + more, source=printable(str(p)))


class _Batch:
    """One batch's state between the steps of :func:`run_batch`: the runs, their records so far
    (resumed, failed to read, computed), the hashes results are stamped with, and the progress
    count reported to the callback."""

    def __init__(self, out: Path, stems, paths, config, callback, total: int) -> None:
        self.out, self.stems, self.paths, self.config = out, stems, paths, config
        # The parallelism is across runs: a task's optimizer runs in its worker's single thread.
        self.task_config = dataclasses.replace(config, method={**config.method, "workers": 1})
        self.callback, self.total, self.done = callback, total, 0
        self.records: dict[str, RunRecord] = {}
        self.measurements: dict[str, Any] = {}
        self.joint_record: RunRecord | None = None
        self.joint_stems: list[str] = []
        self.stale = 0
        cfg_hash = config_hash(config)
        self.cfg_hash = cfg_hash
        self.run_hashes = {stem: file_hash(path) for stem, path in zip(stems, paths, strict=True)}
        self.hashes = {stem: {"run": h, "config": cfg_hash} for stem, h in self.run_hashes.items()}
        self.joint_hashes: dict[str, Any] = {}
        self.directions: dict[str, int] = {}
        self.spread_joint = False

    def report(self, record: RunRecord) -> None:
        self.done += 1
        if self.callback is not None:
            self.callback(record, self.done, self.total)

    def resume(self) -> None:
        """Take the results of an earlier batch whose hashes match; drop the stale ones."""
        out = self.out
        for stem, path in zip(self.stems, self.paths, strict=True):
            doc = _finished(out / stem)
            if doc is None:
                continue
            if self.run_hashes[stem] is not None and doc.get("hashes") == self.hashes[stem]:
                self.records[stem] = RunRecord.from_document(stem, str(path), doc, resumed=True)
                self.report(self.records[stem])
            else:  # computed from another run file or configuration: out of date, redo it
                self.stale += 1
                with contextlib.suppress(OSError):
                    (out / stem / "result.json").unlink()
        for stem in self.stems:
            if stem not in self.records:
                clean_temporaries(out / stem)

    def read_measurements(self, todo: list, *, local: bool, joint: bool) -> None:
        """What each task gets: a local cluster's workers read their runs themselves (in
        parallel, the path); otherwise (and for a joint run, which needs every run) the client
        reads them (a bad file then fails here, without a task) and sends the arrays."""
        if local and not joint:
            self.measurements = {s: p for s, p in todo}
        for stem, path in todo if not joint else zip(self.stems, self.paths, strict=True):
            if stem in self.measurements:
                continue
            try:
                self.measurements[stem], run_hash = read_hashed(
                    path, lambda p: _read_run(p, self.config if joint else None)
                )
                self.run_hashes[stem] = run_hash  # what the result is stamped with: these bytes'
                self.hashes[stem] = {"run": run_hash, "config": self.cfg_hash}
                if joint:
                    self.directions[stem] = _direction(Path(path))
            except InputError as exc:
                if stem not in self.records:
                    self.records[stem] = RunRecord(stem, str(path), "failed", reason=_reason(exc))
                    self.report(self.records[stem])
        self.joint_stems = [s for s in self.stems if s in self.measurements]
        self.joint_hashes = _joint_hashes(
            {s: self.run_hashes[s] for s in self.joint_stems},
            self.cfg_hash,
            {s: self.directions.get(s, 1) for s in self.joint_stems},
        )

    def resume_joint(self) -> None:
        """The joint run of an earlier batch when its hashes match; a failure without runs."""
        self.joint_record, joint_stale = _finished_joint(
            self.out / JOINT_STEM, self.joint_stems, self.joint_hashes
        )
        self.stale += joint_stale
        if self.joint_record is None:
            clean_temporaries(self.out / JOINT_STEM)
        if self.joint_record is not None:
            self.report(self.joint_record)
        elif not self.joint_stems:
            self.joint_record = RunRecord(
                JOINT_STEM, "", "failed", reason="no run could be read for the joint run"
            )
            self.report(self.joint_record)

    def compute(self, client, submit: list, want_joint: bool, workers_seen: int) -> None:
        """Submit the joint task and the runs' chunks, and record each outcome as it lands."""
        from dask.distributed import as_completed

        tag = uuid.uuid4().hex[:8]
        meta: dict[str, Any] = {}
        if want_joint:  # the longest task first, so that it is not left to the end
            dirs = [self.directions.get(s, 1) for s in self.joint_stems]
            f = client.submit(
                _identify_joint_task,
                [self.measurements[s] for s in self.joint_stems],
                self.task_config,
                dirs if any(d != 1 for d in dirs) else None,
                self.spread_joint,
                key=f"vbisi-joint-{tag}",
                priority=10,
                pure=False,
            )
            meta[f.key] = (f, (JOINT_STEM, None))
        meta.update(self._submit_chunks(client, submit, workers_seen, tag))
        futures = [f for f, _ in meta.values()]
        for future in as_completed(futures):
            items = meta[future.key][1]
            joint_task = isinstance(items, tuple)
            try:
                outcome = future.result()
            except Exception as exc:  # any failure is recorded, not raised
                outcome = _Failed(_reason(exc)) if joint_task else [_Failed(_reason(exc))] * len(items)
            pairs = [(items, outcome)] if joint_task else list(zip(items, outcome, strict=True))
            for (stem, path), result in pairs:
                record = self._record(stem, path, result)
                if path is None:
                    self.joint_record = record
                else:
                    self.records[stem] = record
                self.report(record)
            future.release()

    def _submit_chunks(self, client, submit: list, workers_seen: int, tag: str) -> dict[str, Any]:
        """Runs go out in chunks of a few: a task's scheduling and transfer overhead is then
        paid a few times per worker instead of once per run (identifications take well under a
        second), while the chunks stay small enough to balance the load."""
        meta: dict[str, Any] = {}
        n_chunks = max(1, min(len(submit), CHUNKS_PER_WORKER * max(1, workers_seen)))
        for c, chunk in enumerate(np.array_split(np.arange(len(submit)), n_chunks)):
            if chunk.size == 0:
                continue
            items = [submit[i] for i in chunk]
            runs_in = [self.measurements[stem] for stem, _ in items]
            # Workers that read their runs from disk share the file system: they write too.
            shared = all(isinstance(r, Path) for r in runs_in)
            f = client.submit(
                _identify_chunk,
                runs_in,
                self.task_config,
                [(self.out / stem, str(path), self.hashes[stem]) for stem, path in items] if shared else None,
                key=f"vbisi-identify-{c}-{tag}",
                pure=False,
            )
            meta[f.key] = (f, items)
        return meta

    def _record(self, stem: str, path, result) -> RunRecord:
        """The record of one task's outcome, its files written (by the worker or here)."""
        if isinstance(result, _Failed):
            where = "" if path is None else str(path)
            return RunRecord(stem, where, "failed", reason=result.reason)
        result, cpu_s = result
        if isinstance(result, _Written):
            record = RunRecord.from_document(stem, str(path), result.document)
        elif path is None:
            paths_by_stem = dict(zip(self.stems, self.paths, strict=True))
            record = _write_joint(
                self.out / JOINT_STEM,
                result,
                self.config,
                self.joint_stems,
                [paths_by_stem[s] for s in self.joint_stems],
                self.joint_hashes,
            )
        else:
            record = _write_run(self.out / stem, stem, path, result, self.config, self.hashes[stem])
        return dataclasses.replace(record, cpu_s=cpu_s)


def _direction(path: Path) -> int:
    """The run's direction from the ``crossing.json`` beside it (1 when none says)."""
    from vbisi.io.sidecars import read_crossing_sidecar

    meta = read_crossing_sidecar(path.parent, None)
    d = meta.get("direction", 1)
    if isinstance(d, bool) or d not in (1, -1):
        raise InputError(f"must be 1 or -1, got {d!r}", source=meta.get("_source"), field="direction")
    return int(d)


def _read_run(path: Path, config: IdentificationConfig | None):
    from vbisi.app.checks import check_run_fits_known
    from vbisi.app.workflows import make_objective, read_measurement

    measurement = read_measurement(path)
    if config is not None:
        check_run_fits_known(measurement, config, path)  # wheelbase and stated span, as identify does
        make_objective(measurement, config)  # the joint run needs every run to fit the knowns
    return measurement


def _finished(folder: Path) -> dict[str, Any] | None:
    """The ``result.json`` of a finished run, or None (absent or unreadable: redo it)."""
    marker = folder / "result.json"
    if not marker.is_file():
        return None
    try:
        return read_json(marker)
    except InputError:
        return None


def _finished_joint(folder: Path, stems: list[str], hashes: dict[str, Any]) -> tuple[RunRecord | None, int]:
    """The joint result of an earlier batch if it is up to date, and 1 if one was stale."""
    doc = _finished(folder)
    if doc is None:
        return None, 0
    try:
        info = read_json(folder / "joint.json")
    except InputError:
        info = {}
    same_runs = [r.get("stem") for r in info.get("runs", [])] == stems
    if same_runs and None not in hashes["runs"].values() and doc.get("hashes") == hashes:
        return RunRecord.from_document(JOINT_STEM, "", doc, resumed=True), 0
    with contextlib.suppress(OSError):  # computed from other runs or settings: redo
        (folder / "result.json").unlink()
    return None, 1


def _write_run(folder: Path, stem: str, path: Path, result, config, hashes: dict[str, Any]) -> RunRecord:
    from vbisi.app.workflows import result_document, write_identification

    folder.mkdir(exist_ok=True)
    write_identification(folder, result, config, str(path), hashes)
    return RunRecord.from_document(stem, str(path), result_document(result, config, str(path), hashes))


def _write_joint(
    folder: Path, result, config, stems: list[str], paths: list[Path], hashes: dict[str, Any]
) -> RunRecord:
    from vbisi.app.workflows import result_document, write_identification

    folder.mkdir(exist_ok=True)
    names = result.names
    info = {
        "share_vehicle": result.share_vehicle,
        "share_road": result.share_road,
        "parameters": result.joint_params,
        "runs": [
            {
                "stem": s,
                "run": str(p),
                "weight": w,
                "objective": j,
                "parameters": dict(zip(names, x.tolist(), strict=True)),
                "nuisance": _run_nuisance(result, i),
            }
            for i, (s, p, w, j, x) in enumerate(
                zip(stems, paths, result.weights, result.run_fun, result.run_x, strict=True)
            )
        ],
    }
    if result.extra.get("fit_quality") is not None:
        info["fit_quality"] = result.extra["fit_quality"]
    write_json(folder / "joint.json", info)  # before result.json, the marker of a finished run
    sources = [str(p) for p in paths]  # result.json's "run": the list of runs (a joint estimate)
    write_identification(folder, result, config, sources, hashes)
    doc = result_document(result, config, sources, hashes)
    return RunRecord.from_document(JOINT_STEM, "; ".join(sources), doc)


def _run_nuisance(result, i: int) -> dict[str, Any] | None:
    """Run i's nuisance parameters of a joint result, or None: each free one's value, std and ci95
    (``offset_m``; in a shared-road fit of crossings whose preprocessing kept no axle delay also
    ``speed_scale`` and ``drift_m``, ``[joint] speed_scale = "auto"``), a fixed one moved off its
    neutral value with ``fixed``."""
    doc = (result.extra or {}).get("nuisance") or {}
    out = {name[: -len(f"[{i}]")]: v for name, v in doc.items() if name.endswith(f"[{i}]")}
    return out or None


def _stat_row(record: RunRecord) -> dict[str, float]:
    return {**record.parameters, "f1_hz": record.f1_hz}


SUMMARY_FIXED = ("stem", "status", "objective", "evaluations", "wall_s", "f1_hz")
SUMMARY_TAIL = ("ms", "d2", "cpu_s", "resumed", "reason")


def _write_summaries(out: Path, summary: BatchSummary, names, config) -> None:
    columns = [*SUMMARY_FIXED, *names, *SUMMARY_TAIL]
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in summary.runs:
        values = {
            "stem": r.stem,
            "status": r.status,
            "objective": _fmt(r.objective),
            "evaluations": str(r.evaluations),
            "wall_s": _fmt(r.wall_s),
            "f1_hz": _fmt(r.f1_hz),
            "cpu_s": _fmt(r.cpu_s),
            "resumed": str(r.resumed).lower(),
            "reason": r.reason,
        }
        values |= {n: _fmt(r.parameters.get(n, math.nan)) for n in (*names, "ms", "d2")}
        writer.writerow([values[c] for c in columns])
    atomic_write_text(out / "summary.csv", buf.getvalue())
    doc = {
        "runs": [r.to_dict() for r in summary.runs],
        "counts": {s: summary.count(s) for s in STATUSES}
        | {
            "resumed": sum(r.resumed for r in summary.runs),
            "stale": summary.stale,
            "total": len(summary.runs),
        },
        "exit_status": summary.exit_status,
        "statistics": _labelled_statistics(summary.statistics),
        "statistics_note": STATISTICS_NOTE,
        "combined": summary.combined,
        "combined_note": COMBINED_NOTE,
        "joint": None if summary.joint is None else summary.joint.to_dict(),
        "wall_s": summary.wall_s,
        "scheduler": summary.scheduler,
        "n_workers": summary.n_workers,
        "config": config.to_dict(),
    }
    write_json(out / "summary.json", doc)


#: What summary.json's "statistics" hold (written beside them).
STATISTICS_NOTE = (
    "per parameter, over the runs with an estimate: n_runs; mean, median and std_between_runs "
    "(sample standard deviation, n - 1) of the per-run estimates; mean_ci95 = [low, high], the "
    "Student-t 95 % interval of the mean, which assumes independent runs: runs identified under "
    "one shared prior are not, and where the prior supplied a quantity the runs agree on the "
    "prior and this interval shrinks around it (kept for older readers; the interval of the "
    "batch's estimate is combined's); SI units, f1_hz in Hz"
)


def _labelled_statistics(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """:func:`vbisi.inverse.joint.run_statistics` with self-describing keys."""
    return {
        name: {
            "n_runs": s["n"],
            "mean": s["mean"],
            "median": s["median"],
            "std_between_runs": s["std"],
            "mean_ci95": [s["ci_low"], s["ci_high"]],
        }
        for name, s in stats.items()
    }


def _fmt(v: float) -> str:
    return "" if v is None or not math.isfinite(v) else repr(float(v))


def _float(v: Any) -> float:
    return math.nan if v is None else float(v)

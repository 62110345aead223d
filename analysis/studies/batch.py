"""Batch studies through Dask: scenarios x cases x noise seeds -> one table (CSV).

``run_batch(tasks, out_csv, scheduler=None)`` submits every task of
:mod:`analysis.studies.case_studies` to a ``dask.distributed`` cluster (a local one with
one single-threaded worker process per core by default, or the scheduler at the
given address), writes each row to the CSV as soon as it arrives, and skips tasks
whose row is already there -- so an interrupted batch keeps what it computed and a
rerun only does the rest.  A task that fails is recorded with its error, not lost.
"""
from __future__ import annotations

import csv
import json
import logging
import os
from pathlib import Path

from analysis.studies.case_studies import VSUP_KEYS
from cases.errors import BadInputError

__all__ = ["run_batch", "task_key", "completed_keys"]

log = logging.getLogger(__name__)

FIELDS = ["scenario", "kind", "signal", "op_mw", "noise", "noise_type", "seed", "remote_lost_at", "case", "f_target_hz",
          "damping", "freq_hz", "peak_deg", "settling_s", "effort", "mape_percent", "mae_rad",
          "mape_percent_fault_off", "mae_rad_fault_off",
          "step_ms_median", "wall_s", *VSUP_KEYS, "error", "task"]


def task_key(task: dict) -> str:
    return json.dumps(task, sort_keys=True, default=str)


def completed_keys(out_csv: Path) -> set[str]:
    """Tasks already finished (without error) in an existing result table.

    A file that is not such a table (another header, not CSV, not text) is a
    :class:`~cases.errors.BadInputError`: appending rows to it would spoil it.
    """
    out_csv = Path(out_csv)
    if not out_csv.exists():
        return set()
    try:
        with open(out_csv, newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames is None:
                return set()                                    # empty file: a new table
            if list(reader.fieldnames) != FIELDS:
                raise BadInputError(f"batch table {out_csv}: header {reader.fieldnames[:4]}... is not the one "
                                    f"of a factsdse batch table ({FIELDS[:4]}...); give a new --out file")
            return {row["task"] for row in reader if row.get("task") and not row.get("error")}
    except csv.Error as exc:
        raise BadInputError(f"batch table {out_csv}: not a readable CSV file ({exc})") from None
    except UnicodeDecodeError as exc:
        raise BadInputError(f"batch table {out_csv}: not a text file ({exc.reason} at byte {exc.start})") from None


def _run_one(task: dict) -> dict:
    # executed on a worker: one BLAS thread per worker process keeps 2 workers on 2 cores honest
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from analysis.studies.case_studies import run_task
    try:
        return run_task(task)
    except Exception as exc:          # recorded, so the batch goes on and the failure is visible
        return {"scenario": task.get("scenario"), "kind": task.get("kind"), "error": f"{type(exc).__name__}: {exc}",
                "task": task_key(task)}


def run_batch(tasks: list[dict], out_csv, *, scheduler: str | None = None, n_workers: int = 2,
              progress=None) -> Path:
    """Run ``tasks`` (skipping those already in ``out_csv``) and append their rows.

    Parameters
    ----------
    tasks : list of dict
        Case-study tasks (:func:`analysis.studies.case_studies.run_task`).
    out_csv : str or Path
        Result table; created with its header, or appended to when it is a batch table.
    scheduler : str, optional
        Address of a running Dask scheduler; ``None``: a local cluster of ``n_workers`` processes.
    n_workers : int
        Worker processes (one thread each) of the local cluster.
    progress : callable, optional
        Called with one line per finished task.

    Returns
    -------
    Path
        ``out_csv``.
    """
    from dask.distributed import Client, LocalCluster, as_completed
    out_csv = Path(out_csv)
    done = completed_keys(out_csv)
    todo = [t for t in tasks if task_key(t) not in done]
    log.info("batch: %d tasks, %d already done, %d to run", len(tasks), len(tasks) - len(todo), len(todo))
    if not todo:
        return out_csv
    new_file = not out_csv.exists() or out_csv.stat().st_size == 0
    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                 "distributed.worker", "distributed.http.proxy"):
        logging.getLogger(name).setLevel(logging.WARNING)      # the cluster's chatter is not the user's
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.WARNING)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(_run_one, t, pure=False) for t in todo]
        with open(out_csv, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
            if new_file:
                w.writeheader()
            for k, fut in enumerate(as_completed(futures), 1):
                row = fut.result()
                w.writerow(row)
                fh.flush()
                if progress is not None:
                    progress(f"batch {k}/{len(todo)}: {row.get('scenario')} case {row.get('kind')} "
                             f"{'error' if row.get('error') else 'done'}")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return out_csv

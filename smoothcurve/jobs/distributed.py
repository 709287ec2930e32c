"""Planning a batch file on several hosts: each process plans its share, then one merge.

A batch of independent problems needs no collective communication: every process plans the
lines i (0-based) with ``i % count == index`` on its own local devices (sharded there by
:func:`smoothcurve.plan_batch`) and writes its own part file; :func:`merge` then joins the
parts into one results file in the input's line order. So a cluster run is::

    # on every host (index 0..count-1), e.g. from a Slurm or MPI launcher
    smoothcurve batch problems.jsonl --out results.jsonl --distributed
    # once all hosts are done
    smoothcurve merge results.host*of*.jsonl --out results.jsonl

``--distributed`` calls :func:`initialize`, which wraps :func:`jax.distributed.initialize`
and takes the share from JAX (``jax.process_index()``, ``jax.process_count()``). With no
arguments, JAX detects Slurm (``SLURM_JOB_ID``, ``SLURM_NTASKS``, ``SLURM_PROCID``,
``SLURM_STEP_NODELIST``), Open MPI (``OMPI_COMM_WORLD_SIZE``, ``OMPI_COMM_WORLD_RANK``,
``OMPI_MCA_orte_hnp_uri``) and Cloud TPU on its own. Elsewhere set

- ``SMOOTHCURVE_COORDINATOR``: ``host:port`` of process 0 (every process the same);
- ``SMOOTHCURVE_NUM_PROCESSES``: the number of processes;
- ``SMOOTHCURVE_PROCESS_ID``: this process's index, 0 .. count - 1.

Without a cluster at all, ``smoothcurve batch ... --hosts N --host I`` gives the share by hand
(N processes on one machine, or N machines sharing a folder).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..io.files import FileError, read_text, show_path, write_text

ENV = ("SMOOTHCURVE_COORDINATOR", "SMOOTHCURVE_NUM_PROCESSES", "SMOOTHCURVE_PROCESS_ID")


def initialize(coordinator_address=None, num_processes=None, process_id=None, **kwargs):
    """Join the cluster (:func:`jax.distributed.initialize`); returns this process's share
    ``(index, count)``.

    Arguments left None come from ``SMOOTHCURVE_COORDINATOR``, ``SMOOTHCURVE_NUM_PROCESSES``
    and ``SMOOTHCURVE_PROCESS_ID`` when set, else from JAX's own cluster detection (see the
    module docstring). Other keyword arguments go to :func:`jax.distributed.initialize`.
    Call it before any other JAX work in the process.
    """
    import jax

    env = {name: os.environ.get(name) for name in ENV}
    if coordinator_address is None:
        coordinator_address = env["SMOOTHCURVE_COORDINATOR"]
    if num_processes is None and env["SMOOTHCURVE_NUM_PROCESSES"] is not None:
        num_processes = _env_int("SMOOTHCURVE_NUM_PROCESSES", env["SMOOTHCURVE_NUM_PROCESSES"])
    if process_id is None and env["SMOOTHCURVE_PROCESS_ID"] is not None:
        process_id = _env_int("SMOOTHCURVE_PROCESS_ID", env["SMOOTHCURVE_PROCESS_ID"])
    jax.distributed.initialize(
        coordinator_address=coordinator_address,
        num_processes=num_processes,
        process_id=process_id,
        **kwargs,
    )
    return jax.process_index(), jax.process_count()


def _env_int(name: str, value: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"${name} must be an integer, got {value!r}") from None


def part_path(out, index: int, count: int) -> Path:
    """The results file of share ``index`` of ``count``: ``out`` itself for one share, else
    ``<stem>.host<index>of<count><suffix>`` beside it."""
    out = Path(out)
    if count == 1:
        return out
    return out.with_name(f"{out.stem}.host{index}of{count}{out.suffix}")


def merge(parts, out) -> int:
    """Join results files (JSON lines) into ``out``, in input-line order, each id (or id-less
    bad line) once; returns the number of lines written. A torn last line of a part is
    ignored. ``out`` is written whole or not at all."""
    records = {}
    for part in parts:
        for text in read_text(part, "results file (JSON lines)").split("\n"):
            try:
                record = json.loads(text)
            except ValueError:
                continue  # an empty line, or a torn last line of a killed host
            if not isinstance(record, dict) or "line" not in record:
                raise FileError(f"{show_path(part)}: not a smoothcurve batch results file")
            key = ("id", json.dumps(record["id"])) if "id" in record else ("line", record["line"])
            records.setdefault(key, record)
    ordered = sorted(records.values(), key=lambda r: r["line"])
    write_text(out, "".join(json.dumps(r) + "\n" for r in ordered))
    return len(ordered)

"""Compiled programs kept across processes, so that a repeat run (CLI, notebook, script) neither
traces, lowers nor compiles the planner and the statics again.

Two layers share one folder (:func:`enable_compilation_cache`):

- JAX's persistent compilation cache (XLA executables keyed by their HLO), for every jitted call;
- ``executables/``: the package's own cache of whole compiled programs
  (``jax.experimental.serialize_executable``), for the calls that go through :func:`compiled`
  (the planner, its starts and the verification statics). A hit skips tracing and lowering too,
  which the XLA cache cannot (issue 15: 10 s of a 16 s repeat run). Each file is named by a hash
  of everything that shapes the program (the package, JAX and jaxlib versions, the backend and
  device, x64, the function, its static arguments and the shapes and dtypes of its inputs), so
  a stale file is never looked up; a file whose checksum or unpickling fails is rebuilt.

Only load a cache folder you wrote yourself: its files are pickles.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path

import jax
import jaxlib
import numpy as np

_MAGIC = b"smoothcurve-executable-1\n"
_memory: dict = {}  # key -> compiled program, for this process
stats = {"traced": 0, "loaded": 0, "rebuilt": 0}  # counts, for tests and the CLI's timing line


def enable_compilation_cache(path=None) -> Path:
    """Turn on JAX's persistent compilation cache and the package's cache of compiled programs,
    and return their folder.

    The folder is ``path``, else ``$SMOOTHCURVE_CACHE_DIR``, else ``~/.cache/smoothcurve/jax``.
    XLA programs that took at least 0.5 s to compile are stored; a later process with the same
    JAX version, flags and shapes loads them. The planner's and the verification's whole
    programs are stored under ``executables/``. Call it before the first plan of a session.
    """
    default = Path.home() / ".cache" / "smoothcurve" / "jax"
    cache = Path(path if path is not None else os.environ.get("SMOOTHCURVE_CACHE_DIR", default))
    cache.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return cache


def _folder() -> Path | None:
    """``executables/`` of the enabled cache, or None when no cache is enabled."""
    root = jax.config.jax_compilation_cache_dir
    return Path(root) / "executables" if root else None


def _avals(args) -> tuple:
    """The tree structure and every leaf's shape and dtype: what a program is compiled for."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    shapes = tuple((np.shape(x), str(getattr(x, "dtype", type(x).__name__))) for x in leaves)
    return treedef, shapes


def _signature(program_key) -> str:
    from . import __version__

    device = jax.devices()[0]
    name, key, treedef, shapes = program_key
    parts = (
        __version__,
        jax.__version__,
        jaxlib.__version__,
        device.platform,
        getattr(device, "device_kind", ""),
        jax.config.jax_enable_x64,
        name,
        repr(key),
        str(treedef),
        shapes,
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _load(path: Path):
    from jax.experimental.serialize_executable import deserialize_and_load

    blob = path.read_bytes()
    head = len(_MAGIC) + 64
    if not blob.startswith(_MAGIC) or len(blob) <= head:
        raise ValueError("not a smoothcurve executable")
    digest, body = blob[len(_MAGIC) : head].decode(), blob[head:]
    if hashlib.sha256(body).hexdigest() != digest:
        raise ValueError("checksum mismatch")
    payload, in_tree, out_tree = pickle.loads(body)
    return deserialize_and_load(payload, in_tree, out_tree)


def _store(path: Path, program) -> None:
    from jax.experimental.serialize_executable import serialize

    body = pickle.dumps(serialize(program))
    blob = _MAGIC + hashlib.sha256(body).hexdigest().encode() + body
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        f.write(blob)
    os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the whole new one


def compiled(fn, name: str, key, args, static: dict):
    """``fn.lower(*args, **static).compile()``, kept in memory and, when the cache is enabled, on
    disk (see the module docstring). ``key`` must hold the static arguments and every static
    field of the inputs; the shapes and dtypes of ``args`` are added to it here."""
    program_key = (name, key, *_avals(args))
    program = _memory.get(program_key)
    if program is not None:
        return program
    folder = _folder()
    path = folder / f"{_signature(program_key)}.bin" if folder is not None else None
    if path is not None and path.exists():
        try:
            program = _load(path)
            stats["loaded"] += 1
        except Exception:  # corrupt, truncated or from an incompatible build: rebuild it
            stats["rebuilt"] += 1
            program = None
    if program is None:
        program = fn.lower(*args, **static).compile()
        stats["traced"] += 1
        if path is not None:
            try:
                _store(path, program)
            except Exception:  # a read-only or full disk only costs the next run a compile
                pass
    _memory[program_key] = program
    return program

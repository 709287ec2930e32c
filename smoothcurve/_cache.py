"""JAX's persistent compilation cache, so that a repeat run (CLI, notebook, script) loads the
planner's compiled programs from disk instead of compiling them again."""

from __future__ import annotations

import os
from pathlib import Path

import jax


def enable_compilation_cache(path=None) -> Path:
    """Turn on JAX's persistent compilation cache and return its folder.

    The folder is ``path``, else ``$SMOOTHCURVE_CACHE_DIR``, else ``~/.cache/smoothcurve/jax``.
    Programs that took at least 0.5 s to compile are stored; a later process with the same JAX
    version, flags and shapes loads them. Call it before the first plan of a session.
    """
    default = Path.home() / ".cache" / "smoothcurve" / "jax"
    cache = Path(path if path is not None else os.environ.get("SMOOTHCURVE_CACHE_DIR", default))
    cache.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return cache

import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

# A persistent compilation cache for the session, fresh each run (unless the variable is set),
# one folder per xdist worker: a worker's subprocesses (the CLI, the notebooks' kernels, which
# call smoothcurve.enable_compilation_cache) inherit its folder and load what it compiled, but two
# workers never read and write one folder at once. Two CI runs that shared one folder between
# the workers (one without the cache's file lock, one with it) each lost a worker to an XLA abort
# while it deserialized a cache entry.
os.environ.setdefault("SMOOTHCURVE_CACHE_DIR", tempfile.mkdtemp(prefix="smoothcurve-test-cache-"))
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["SMOOTHCURVE_CACHE_DIR"] = os.path.join(
        os.environ["SMOOTHCURVE_CACHE_DIR"], os.environ["PYTEST_XDIST_WORKER"]
    )
import smoothcurve  # noqa: E402

smoothcurve.enable_compilation_cache()


def pytest_collection_modifyitems(items):
    """Run the notebooks first: they are one file (one xdist worker under ``--dist loadfile``)
    and the longest, so starting them first keeps them off the end of the run."""
    items.sort(key=lambda item: "test_notebooks.py" not in item.nodeid)

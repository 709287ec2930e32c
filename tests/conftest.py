import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)

# A persistent compilation cache for the session, fresh each run (unless the variable is set),
# one folder per xdist worker: a worker's subprocesses (the CLI, the notebooks' kernels, which
# call smoothcurve.enable_compilation_cache) inherit its folder and load what it compiled, but two
# workers never read and write one folder at once. Two CI runs that shared one folder between
# the workers (one without the cache's file lock, one with it) each lost a worker to an XLA abort
# while it deserialized a cache entry.
# The folder this run made (the controller's, under xdist), removed when the run ends.
_made = None
if "SMOOTHCURVE_CACHE_DIR" not in os.environ:
    _made = tempfile.mkdtemp(prefix="smoothcurve-test-cache-")
    os.environ["SMOOTHCURVE_CACHE_DIR"] = _made
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["SMOOTHCURVE_CACHE_DIR"] = os.path.join(
        os.environ["SMOOTHCURVE_CACHE_DIR"], os.environ["PYTEST_XDIST_WORKER"]
    )
from helpers import mappings  # noqa: E402

import smoothcurve  # noqa: E402

smoothcurve.enable_compilation_cache()


def pytest_unconfigure(config):
    """Remove the cache folder this run made (hundreds of MB of XLA programs)."""
    if _made is not None:
        shutil.rmtree(_made, ignore_errors=True)


def pytest_collection_modifyitems(items):
    """Run the notebooks first: they are one file (one xdist worker under ``--dist loadfile``)
    and the longest, so starting them first keeps them off the end of the run."""
    items.sort(key=lambda item: "test_notebooks.py" not in item.nodeid)


@pytest.fixture(autouse=True, scope="module")
def _free_programs_after_each_file():
    """Free the compiled programs after each test file (they stay on disk, for files that need
    them again). Each compiled program keeps about three memory mappings of machine code: one
    long-lived xdist worker of a CI run reached Linux's default limit of 65,530 after ~40
    minutes and XLA aborted, killing the worker mid-test."""
    yield
    smoothcurve.clear_programs()


@pytest.fixture(autouse=True)
def _free_programs_when_mappings_run_high():
    """Within a long file, free them once the mappings pass half the usual limit."""
    yield
    if mappings() > 30_000:
        smoothcurve.clear_programs()

import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

# One persistent compilation cache for the session, fresh each run (unless the variable is set):
# the xdist workers and the notebooks' kernels (which call smoothcurve.enable_compilation_cache)
# inherit it from the controller, and load each other's compiled planners instead of compiling
# the same shapes twice.
os.environ.setdefault("SMOOTHCURVE_CACHE_DIR", tempfile.mkdtemp(prefix="smoothcurve-test-cache-"))
import smoothcurve  # noqa: E402

smoothcurve.enable_compilation_cache()


def pytest_collection_modifyitems(items):
    """Run the notebooks first: they are one file (one xdist worker under ``--dist loadfile``)
    and the longest, so starting them first keeps them off the end of the run."""
    items.sort(key=lambda item: "test_notebooks.py" not in item.nodeid)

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

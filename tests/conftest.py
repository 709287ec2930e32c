import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

# One persistent compilation cache for the session, fresh each run: the notebooks' kernels (which
# call smoothcurve.enable_compilation_cache, and inherit this variable) and the tests load each
# other's compiled planners instead of compiling the same shapes twice.
os.environ["SMOOTHCURVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="smoothcurve-test-cache-")
import smoothcurve  # noqa: E402

smoothcurve.enable_compilation_cache()

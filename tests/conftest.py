import os
import shutil
import tempfile

# JAX adds the cache folder's path to every program's persistent-cache key (it names a folder
# for XLA's GPU caches in each compile's options, on the CPU too), so two folders never share a
# key. Without those GPU caches (this suite runs on the CPU) a program has one key in every
# worker's folder, and `benchmarks/suite_profile.py` can tell which ones both workers compiled.
# Set before JAX is imported, so the CLI and notebook processes that tests start inherit it.
os.environ.setdefault("JAX_PERSISTENT_CACHE_ENABLE_XLA_CACHES", "none")

import jax  # noqa: E402
import pytest  # noqa: E402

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


# Files that compile the same large programs run on one xdist worker (``--dist loadgroup``): the
# later ones load from that worker's cache folder what the first compiled. Every other file is a
# group of its own. These share statics kernels (an arm leaning on a circle, a box, the
# contact-adapted pieces) that a run with one group per file compiled in both workers, 4-49 s
# each: about 140 s of the suite's 1220 s of XLA compiles in one run (a pytest plugin that logged
# each compile with its persistent-cache key, 2026-12-24), 38 s in another. How much depends on
# which worker each file happens to land on; the groups bound it (29 s, all small programs).
SHARED_WORKER = {
    "test_adapted.py": "arms-and-pieces",
    "test_arm.py": "arms-and-pieces",
    "test_arm_plan.py": "arms-and-pieces",
    "test_trajectory.py": "arms-and-pieces",
    "test_statics.py": "arms-and-pieces",
    "test_cache.py": "arms-and-pieces",
    "test_replan.py": "arms-and-pieces",  # the examples' plans of test_adapted and test_arm_plan
    "test_shapes.py": "boxes",
    "test_two_contacts.py": "boxes",
    "test_statics_grad.py": "boxes",
}


def pytest_addoption(parser):
    parser.addoption(
        "--slow",
        action="store_true",
        help="also run the slow tier (tests marked slow, the notebooks among them)",
    )


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: a long test, run only with --slow (the default tier stays fast)"
    )


def pytest_collection_modifyitems(config, items):
    """Leave out the slow tier unless ``--slow`` is given; then run the notebooks first, then
    the groups of :data:`SHARED_WORKER`, then the other files (each in collection order): xdist
    hands a group to one worker, in the order its first test comes, so the longest units start
    first and the short files fill in at the end."""
    if not config.getoption("--slow"):
        slow = [item for item in items if item.get_closest_marker("slow")]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if not item.get_closest_marker("slow")]
    for item in items:
        file = item.path.name
        item.add_marker(pytest.mark.xdist_group(SHARED_WORKER.get(file, file)))
    items.sort(
        key=lambda item: (
            item.path.name != "test_notebooks.py",
            item.path.name not in SHARED_WORKER,
        )
    )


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

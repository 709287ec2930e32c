import os
import shutil
import tempfile

# JAX adds the cache folder's path to every program's persistent-cache key (it names a folder
# for XLA's GPU caches in each compile's options, on the CPU too), so two folders never share a
# key. Without those GPU caches (this suite runs on the CPU) a program has one key in every
# worker's folder, and `benchmarks/suite_profile.py` can tell which ones both workers compiled.
# Set before JAX is imported, so the CLI and notebook processes that tests start inherit it.
os.environ.setdefault("JAX_PERSISTENT_CACHE_ENABLE_XLA_CACHES", "none")
# Every program compiles with XLA's backend optimisation off: compiling is most of the suite's
# time, and this shortens it. The values are the same up to rounding (LLVM
# fuses no multiply-add then); test_cache.py's warmup test runs the command line with the options
# users get and checks that it plans what the suite's options plan, and test_analytic.py checks
# the sincos kernel's last bits with them too. QUICK_XLA_FLAGS is the flag those tests remove.
QUICK_XLA_FLAGS = "--xla_backend_optimization_level=0"
if QUICK_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {QUICK_XLA_FLAGS}".strip()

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
    # the adapted plans of on_the_rod and three_modules at 16 starts, as test_adapted's
    "test_plan_jacobian.py": "arms-and-pieces",
    # behind_obstacle at 16 starts, contact on and off (test_replan's and notebook 03's); with
    # --slow only (SLOW_TIER_ONLY)
    "test_planning.py": "arms-and-pieces",
    "test_shapes.py": "boxes",
    "test_two_contacts.py": "boxes",
    "test_statics_grad.py": "boxes",
    # the frictional kernels of the example's segment on its post (and notebook 07's)
    "test_friction.py": "friction",
    "test_trajectory_friction.py": "friction",
    "test_exact_rod_friction.py": "friction",
}
# Notebooks that plan what a group's tests plan run in that group, after its test files: their
# kernels inherit the worker's cache folder and load those programs instead of compiling them.
# 03 plans the examples behind_obstacle (global, 16 starts, contact on and off) as test_planning
# does and on_the_rod (global and adapted, 16 starts) as test_adapted does: run alone, after
# those two files, in 18 s instead of 96 s (one busy 2-core machine, 2026-12-25). 05 plans
# test_trajectory's scenes (16 starts, 12 steps, 6 N a step): 52 s after it instead of 158 s.
# 01 (its three-module arm, free and under a tip load) and 06 (the default segment leaning on a
# circle, with and without a tip load, and its gradients) solve the statics of
# test_statics_grad: 06's first two cells took 8 s after it instead of 44 s, 01's arm 5 s
# instead of 18 s. The other notebooks are one group, "notebooks".
NOTEBOOK_GROUP = {
    "03_planning_behind_an_obstacle": "arms-and-pieces",
    "05_trajectories": "arms-and-pieces",
    "01_model_tour": "boxes",
    "06_differentiable_statics": "boxes",
    "07_friction": "friction",
}
# With --slow, the groups that start first (the longest, in this order); then the others, in
# collection order. xdist hands the next group to whichever worker runs low on work.
FIRST_GROUPS = ("arms-and-pieces", "boxes", "friction", "notebooks")
# Files that join their group only with --slow: the fast tier keeps the grouping it was timed
# with (the notebooks' file first, then the groups, then the other files).
SLOW_TIER_ONLY = {"test_planning.py"}


def _group(item, slow: bool) -> str:
    file = item.path.name
    if file == "test_notebooks.py":
        callspec = getattr(item, "callspec", None)
        name = callspec.id if callspec is not None else ""
        return NOTEBOOK_GROUP.get(name, "notebooks")
    if not slow and file in SLOW_TIER_ONLY:
        return file
    return SHARED_WORKER.get(file, file)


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
    """Leave out the slow tier unless ``--slow`` is given; then order the groups (xdist hands a
    group to one worker, in the order its first test comes, so the longest units start first and
    the short files fill in at the end). With ``--slow``: those of :data:`FIRST_GROUPS` first, in
    that order, then the others (each in collection order), and within a group its notebooks
    last, after the tests whose programs they load. Without: the notebooks' file, then the
    groups of :data:`SHARED_WORKER`, then the other files."""
    run_slow = config.getoption("--slow")
    if not run_slow:
        slow = [item for item in items if item.get_closest_marker("slow")]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if not item.get_closest_marker("slow")]
    groups = {}
    for item in items:
        groups[item] = _group(item, run_slow)
        item.add_marker(pytest.mark.xdist_group(groups[item]))
    if not run_slow:
        items.sort(
            key=lambda item: (
                item.path.name != "test_notebooks.py",
                groups[item] == item.path.name,
            )
        )
        return
    first = {name: rank for rank, name in enumerate(FIRST_GROUPS)}
    items.sort(
        key=lambda item: (
            first.get(groups[item], len(first)),
            item.path.name == "test_notebooks.py",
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

"""The cache of compiled programs (issue 15): a repeat process loads instead of tracing, a corrupt
file is rebuilt, and the loaded program gives the traced program's results bit for bit."""

import json
import subprocess
import sys

import numpy as np

SCRIPT = """
import json, sys
import jax, numpy as np
import smoothcurve as sc
from smoothcurve import _cache
from smoothcurve._config import example_path
from smoothcurve._planning import _timed_starts

if sys.argv[1] != "none":  # "none": no cache, the plain trace, lower and compile
    sc.enable_compilation_cache(sys.argv[1])
problem, _ = sc.load_problem(example_path())
(z,), _, _ = _timed_starts([problem], [jax.random.key(3)], 8, True)
print(json.dumps({"stats": _cache.stats, "z": np.asarray(z).tolist()}))
"""


def _run(cache_dir):
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(cache_dir)],
        capture_output=True,
        text=True,
        check=True,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["stats"], np.asarray(result["z"])


def test_repeat_process_loads_and_a_corrupt_file_is_rebuilt(tmp_path):
    plain, z_plain = _run("none")
    assert plain == {"traced": 1, "loaded": 0, "rebuilt": 0}
    first, z_traced = _run(tmp_path)
    np.testing.assert_array_equal(z_traced, z_plain)  # the exported program = the traced one
    assert first == {"traced": 1, "loaded": 0, "rebuilt": 0}
    files = list((tmp_path / "programs").glob("*.bin"))
    assert len(files) == 1

    second, z_loaded = _run(tmp_path)
    assert second == {"traced": 0, "loaded": 1, "rebuilt": 0}  # no tracing in a fresh process
    np.testing.assert_array_equal(z_loaded, z_traced)

    blob = bytearray(files[0].read_bytes())
    blob[len(blob) // 2] ^= 0xFF  # one flipped byte: the checksum no longer matches
    files[0].write_bytes(bytes(blob))
    third, z_rebuilt = _run(tmp_path)
    assert third == {"traced": 1, "loaded": 0, "rebuilt": 1}
    np.testing.assert_array_equal(z_rebuilt, z_traced)

    files[0].write_bytes(b"not a program")  # truncated or foreign: rebuilt as well
    fourth, _ = _run(tmp_path)
    assert fourth == {"traced": 1, "loaded": 0, "rebuilt": 1}
    fifth, z_again = _run(tmp_path)  # and the rebuilt file is good again
    assert fifth == {"traced": 0, "loaded": 1, "rebuilt": 0}
    np.testing.assert_array_equal(z_again, z_traced)


LAZY = """
import sys
import smoothcurve
import smoothcurve.cli as cli
try:
    cli.main(["--help"])
except SystemExit:
    pass
try:
    cli.main(["plan", "--example", "--json", "/nonexistent-folder/x.json"])
except SystemExit:
    pass
print("jax" in sys.modules)
import smoothcurve as sc
print(sc.tip_pose(sc.Segment(), [1.0, 0.0, 0.0, 1.0]).dtype)
"""


def test_import_help_and_a_refused_argument_do_not_import_jax():
    """Issue 15: ``import smoothcurve``, ``--help`` and a bad output path answer without JAX;
    the first public name that needs it imports it, in float64."""
    out = subprocess.run([sys.executable, "-c", LAZY], capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    assert lines[-2] == "False", out.stdout + out.stderr
    assert lines[-1] == "float64"

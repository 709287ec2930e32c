"""Build the programs that come with the package (``smoothcurve/_programs/``), so that a first
``smoothcurve plan --example`` traces nothing, and on a CPU like the one they were built on
compiles nothing either (see :mod:`smoothcurve._cache`).

    python -m smoothcurve._shipped

Each example in :data:`EXAMPLES` is planned by the CLI in a fresh process with an empty cache
folder (and the shipped programs ignored); the programs it exported (``<signature>.bin``) and
their machine code (``<signature>.exe.xz``, LZMA-compressed: 10-14 times smaller) replace the
folder's contents. ``MANIFEST.json`` records what they were built from: the package's source,
the jax and jaxlib versions, and the machine (its architecture and CPU feature flags). Run it
after every change to the package's source: the programs are named by a hash of that source, so
after a change none is found (runs stay correct, they only trace again), and
``tests/test_cache.py`` fails until they are rebuilt.
"""

from __future__ import annotations

import json
import lzma
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

EXAMPLES = ("on_the_rod", "three_modules")  # plan --example (the default) and the arm


def manifest() -> dict:
    """What programs built now would be built from: the package's source hash and versions."""
    import jax
    import jaxlib

    from . import _cache

    return {"source": _cache._source(), "jax": jax.__version__, "jaxlib": jaxlib.__version__}


def _shipped_name(file: str) -> str:
    """``<signature>.exe.xz``, the shipped name of the cache's ``<signature>-<machine>.exe``."""
    return f"{file.rpartition('-')[0]}.exe.xz"


def build(folder: Path | None = None) -> dict:
    """Rebuild the shipped programs into ``folder`` (default: the package's ``_programs/``) and
    return the manifest written beside them."""
    from . import _cache

    folder = Path(folder) if folder is not None else _cache.SHIPPED
    files: dict[str, list[str]] = {}
    code: dict[str, list[str]] = {}  # each example's executables, as the cache names them
    with tempfile.TemporaryDirectory() as tmp:
        for name in EXAMPLES:
            cache = Path(tmp) / name
            env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=str(cache), SMOOTHCURVE_NO_SHIPPED="1")
            env.pop("XLA_FLAGS", None)  # built for XLA's defaults: programs are named by flags
            cmd = [sys.executable, "-c", "from smoothcurve.cli import entry; entry()"]
            done = subprocess.run([*cmd, "plan", "--example", name], env=env)
            if done.returncode not in (0, 1):  # 1: planned but not solved, still built
                raise RuntimeError(f"plan --example {name} failed ({done.returncode})")
            files[name] = sorted(p.name for p in (cache / "programs").glob("*.bin"))
            # <signature>-<machine>.exe: this machine's code of each program, compiled in that run
            code[name] = sorted(p.name for p in (cache / "programs").glob("*.exe"))
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        for name, names in files.items():
            for file in names:
                shutil.copyfile(Path(tmp) / name / "programs" / file, folder / file)
            for file in code[name]:
                body = (Path(tmp) / name / "programs" / file).read_bytes()
                (folder / _shipped_name(file)).write_bytes(lzma.compress(body))
    info = {**manifest(), "machine": _cache.machine_info(), "examples": files}
    info["machine_code"] = {name: [_shipped_name(f) for f in files] for name, files in code.items()}
    (folder / "MANIFEST.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


if __name__ == "__main__":
    out = build()
    n, m = (sum(map(len, out[k].values())) for k in ("examples", "machine_code"))
    print(f"{n} programs and {m} executables for {', '.join(out['examples'])}")

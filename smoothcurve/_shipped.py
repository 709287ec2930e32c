"""Build the exported programs that come with the package (``smoothcurve/_programs/``), so that
a first ``smoothcurve plan --example`` traces nothing (see :mod:`smoothcurve._cache`).

    python -m smoothcurve._shipped

Each example in :data:`EXAMPLES` is planned by the CLI in a fresh process with an empty cache
folder (and the shipped programs ignored); the programs it exported replace the folder's
contents. ``MANIFEST.json`` records what they were built from. Run it after every change to the
package's source: the programs are named by a hash of that source, so after a change none is
found (runs stay correct, they only trace again), and ``tests/test_cache.py`` fails until they
are rebuilt.
"""

from __future__ import annotations

import json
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


def build(folder: Path | None = None) -> dict:
    """Rebuild the shipped programs into ``folder`` (default: the package's ``_programs/``) and
    return the manifest written beside them."""
    from . import _cache

    folder = Path(folder) if folder is not None else _cache.SHIPPED
    files: dict[str, list[str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in EXAMPLES:
            cache = Path(tmp) / name
            env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=str(cache), SMOOTHCURVE_NO_SHIPPED="1")
            cmd = [sys.executable, "-c", "from smoothcurve.cli import entry; entry()"]
            done = subprocess.run([*cmd, "plan", "--example", name], env=env)
            if done.returncode not in (0, 1):  # 1: planned but not solved, still built
                raise RuntimeError(f"plan --example {name} failed ({done.returncode})")
            files[name] = sorted(p.name for p in (cache / "programs").glob("*.bin"))
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        for name, names in files.items():
            for file in names:
                shutil.copyfile(Path(tmp) / name / "programs" / file, folder / file)
    info = {**manifest(), "examples": files}
    (folder / "MANIFEST.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


if __name__ == "__main__":
    out = build()
    print(f"{sum(map(len, out['examples'].values()))} programs for {', '.join(out['examples'])}")

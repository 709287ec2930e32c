"""What machine a benchmark ran on, and where its table goes (benchmarks/results/)."""

import os
import platform
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, or "unknown CPU"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def machine() -> str:
    """CPU model, core count, system and JAX version, for a table's "Machine:" line."""
    import jax

    return f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()}, jax {jax.__version__}"


def write_result(name: str, lines: list, echo: bool = True) -> Path:
    """Write a Markdown table to benchmarks/results/NAME, print it (unless ``echo`` is False)
    and where it went; returns the path."""
    out = RESULTS / name
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    if echo:
        print("\n".join(lines))
    print(f"wrote {out}")
    return out

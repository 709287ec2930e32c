"""Batched tip pose + tip Jacobian: autodiff vs the fused closed form vs NumPy vs the sin/cos floor.

Run from the repository root:  python benchmarks/kinematics.py [--batches 100000 1000000]

Every method computes, for each random q = [alpha_1..alpha_3, L] in the batch (float64, n_modes
= 3, the default 20 Gauss nodes), the tip pose (3,) and the tip Jacobian (3, 4):

  (a) autodiff: jit(vmap) of smoothcurve's tip_pose kernel and jax.jacfwd of it;
  (b) analytic: jit(vmap) of smoothcurve.model.analytic.tip_pose_and_jacobian, one shared sin/cos
      per node;
  (c) NumPy: the same quadrature, vectorised over the batch;
  (d) floor: jnp.sin and jnp.cos of the batch x nodes headings alone (summed over the nodes,
      so that writing them out is not timed), the evaluations the quadrature needs.

(a) and (b) also run chunked, ``jax.lax.map(..., batch_size=CHUNK)`` under jit: the same vmap
over slices of the batch, which keeps the batch x nodes intermediates in cache. Every jitted
function is compiled first (compile time reported separately), every timing ends with
block_until_ready, and the methods run interleaved, best of several repeats. The other users
of this machine share its cores, so the load average is recorded with the table.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _machine import cpu_model

import smoothcurve as sc
from smoothcurve.model import analytic
from smoothcurve.model.kinematics import _tip_jacobian, tip_pose_unchecked

N_MODES = 3
CHUNK = 8192
RESULTS = Path(__file__).resolve().parent / "results" / "kinematics.md"
AUTODIFF = "(a) autodiff, jit(vmap)"
FUSED = "(b) analytic fused, jit(vmap)"
NUMPY = "(c) NumPy, vectorised"
FLOOR = "(d) floor: jnp.sin + jnp.cos"
OUTPUTS = "(e) writing the output arrays alone"
NOTES = """
Notes:
- (d) is XLA's own float64 sin and cos. The fused kernel does not use them: it evaluates sin
  and cos together from one shared range reduction and fdlibm's polynomials, in plain
  arithmetic that XLA vectorises and fuses (within 2 ulp of libm; `smoothcurve._core.trig.sincos`).
  (d') times that shared sin/cos alone on the same headings; it is why (b) can beat (d).
- (e) bounds every method from below: at 1e6 the 120 MB of results land in fresh pages.
- "chunked" maps the same vmapped kernel over slices of 8192 configurations, so the
  batch x nodes intermediates stay in cache instead of going through memory.
"""


def random_q(count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(-2 * np.pi, 2 * np.pi, (count, N_MODES))
    return np.column_stack([alpha, rng.uniform(0.5, 1.5, count)])


def numpy_tip_pose_and_jacobian(seg: sc.Segment, qs: np.ndarray):
    """The tip quadrature in NumPy: pose (N, 3) and Jacobian (N, 3, n+1), one sin/cos per node."""
    b, wb = analytic._tip_rule(seg.n_modes, seg.n_nodes)  # (n, m) and [w; w b] (n+1, m)
    n = seg.n_modes
    L = qs[:, n]
    phi = qs[:, :n] @ b
    mc = np.cos(phi) @ wb.T
    ms = np.sin(phi) @ wb.T
    pose = np.empty((len(qs), 3))
    pose[:, 0] = L * mc[:, 0]
    pose[:, 1] = L * ms[:, 0]
    pose[:, 2] = qs[:, 0]
    jac = np.zeros((len(qs), 3, n + 1))
    jac[:, 0, :n] = -L[:, None] * ms[:, 1:]
    jac[:, 0, n] = mc[:, 0]
    jac[:, 1, :n] = L[:, None] * mc[:, 1:]
    jac[:, 1, n] = ms[:, 0]
    jac[:, 2, 0] = 1.0
    return pose, jac


def methods(seg: sc.Segment):
    """The jitted JAX methods, each a function of the batch of configurations (N, n+1)."""

    def autodiff(q):
        return tip_pose_unchecked(seg, q), _tip_jacobian(seg, q)

    def fused(q):
        return analytic.tip_pose_and_jacobian(seg, q)

    return {
        AUTODIFF: jax.jit(jax.vmap(autodiff)),
        "(a) autodiff, chunked": jax.jit(lambda qs: jax.lax.map(autodiff, qs, batch_size=CHUNK)),
        FUSED: jax.jit(jax.vmap(fused)),
        "(b) analytic fused, chunked": jax.jit(lambda qs: jax.lax.map(fused, qs, batch_size=CHUNK)),
    }


def floors():
    """The sin/cos evaluations alone, on precomputed headings (N, nodes)."""
    return {
        FLOOR: jax.jit(lambda phi: jnp.sum(jnp.sin(phi), axis=1) + jnp.sum(jnp.cos(phi), axis=1)),
        "(d') the fused kernel's shared sin/cos": jax.jit(
            lambda phi: sum(jnp.sum(v, axis=1) for v in analytic.sincos(phi))
        ),
    }


def write_outputs(seg: sc.Segment):
    """(e): arrays of the pose and Jacobian shapes filled by trivial arithmetic: the cost of
    writing the results alone, which no method avoids."""
    n = seg.n_modes

    def outputs(q):
        return 2.0 * q[:3], jnp.broadcast_to(2.0 * q, (3, n + 1))

    return jax.jit(jax.vmap(outputs))


def compile_seconds(f, x) -> tuple[float, object]:
    t0 = time.perf_counter()
    compiled = f.lower(x).compile()
    return time.perf_counter() - t0, compiled


def best_times(cases: dict, repeats: int) -> dict:
    """Interleaved repeats of each (function, argument); the best wall time of each."""
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(repeats):
        for name, (f, x) in cases.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(x))
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def max_diff(a, b) -> float:
    return max(
        float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in zip(a, b, strict=True)
    )


def machine() -> dict:
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu_model(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "backend": jax.default_backend(),
    }


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def run(batch: int, repeats: int, seg: sc.Segment) -> tuple[list, dict]:
    qs_np = random_q(batch)
    qs = jnp.asarray(qs_np)
    b, _ = analytic._tip_rule(seg.n_modes, seg.n_nodes)
    phi = jnp.asarray(qs_np[:, :-1] @ b)

    cases, compile_s = {}, {}
    for name, f in methods(seg).items():
        compile_s[name], compiled = compile_seconds(f, qs)
        cases[name] = (compiled, qs)
    cases[NUMPY] = (lambda x: numpy_tip_pose_and_jacobian(seg, x), qs_np)
    for name, f in floors().items():
        compile_s[name], compiled = compile_seconds(f, phi)
        cases[name] = (compiled, phi)
    compile_s[OUTPUTS], compiled = compile_seconds(write_outputs(seg), qs)
    cases[OUTPUTS] = (compiled, qs)

    # Agreement on the whole batch (and a warm-up of every case).
    outputs = {name: jax.block_until_ready(f(x)) for name, (f, x) in cases.items()}
    agreement = {
        name: max_diff(outputs[name], outputs[NUMPY])
        for name in outputs
        if name.startswith(("(a)", "(b)", "(c)"))
    }
    agreement["(b) vs (a)"] = max_diff(outputs[FUSED], outputs[AUTODIFF])
    del outputs

    best = best_times(cases, repeats)
    rows = []
    numpy_rate = batch / best[NUMPY]
    floor_rate = batch / best[FLOOR]
    for name, t in best.items():
        rate = batch / t
        rows.append(
            {
                "method": name,
                "batch": batch,
                "compile_s": compile_s.get(name),
                "time_ms": 1e3 * t,
                "rate": rate,
                "vs_numpy": rate / numpy_rate,
                "vs_floor": rate / floor_rate,
                "max_diff": agreement.get(name),
            }
        )
    return rows, agreement


def table(rows: list) -> str:
    head = (
        "| method | batch | compile (s) | best time (ms) | M evals/s | × NumPy | × floor "
        "| max abs diff vs NumPy |\n|---|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        compile_s = "" if r["compile_s"] is None else f"{r['compile_s']:.2f}"
        diff = "" if r["max_diff"] is None else f"{r['max_diff']:.1e}"
        lines.append(
            f"| {r['method']} | {r['batch']:.0e} | {compile_s} | {r['time_ms']:.1f} "
            f"| {r['rate'] / 1e6:.2f} | {r['vs_numpy']:.2f} | {r['vs_floor']:.2f} | {diff} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    seg = sc.Segment(n_modes=N_MODES)
    info = machine()
    load_before = load_average()
    rows = []
    for batch in args.batches:
        batch_rows, agreement = run(batch, args.repeats, seg)
        rows += batch_rows
        print(f"batch {batch}: max |diff| of pose and Jacobian vs (c) NumPy: {agreement}")
    load_after = load_average()

    text = (
        "# Batched tip pose + tip Jacobian throughput\n\n"
        f"Written by `benchmarks/kinematics.py` on {datetime.date.today().isoformat()}: "
        f"float64, n_modes = {seg.n_modes}, {seg.n_nodes} Gauss nodes, random q with "
        "|alpha_k| <= 2 pi and L in [0.5, 1.5] m. One evaluation is the pose (3,) and the "
        f"Jacobian (3, {seg.n_modes + 1}) of one configuration. Best of {args.repeats} "
        f"interleaved repeats; chunked = `jax.lax.map(..., batch_size={CHUNK})` under jit. "
        "× floor compares with (d), the jnp.sin and jnp.cos evaluations alone.\n\n"
        f"Machine: {info['nproc']} cores, {info['cpu']}, Python {info['python']}, "
        f"jax {info['jax']} ({info['backend']}), NumPy {info['numpy']}. "
        f"Load average (1, 5, 15 min) before: {load_before}; after: {load_after} "
        "(other jobs share these cores, so times are upper bounds).\n\n" + table(rows) + NOTES
    )
    print(text)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    print(f"written to {args.output}")


if __name__ == "__main__":
    main()

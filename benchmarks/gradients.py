"""The cost of a statics derivative against the statics solve itself (issue 17).

    python benchmarks/gradients.py [--repeats 20]

For the built-in example's forces (leaning on its obstacle) and for a free arc: the solve
(`solve_statics`), a forward-mode Jacobian of the tip pose with respect to the two forces
(`jacfwd`), a reverse-mode one (`jacrev`), the gradient of the tip x with respect to the
module parameters (`grad`, EI, k_axial, L0, d) and the 3 x 3 tip compliance in both models
(and, after the table, its error against the exact rod). Each is called
once to compile, then timed as the median of ``--repeats`` calls. The derivatives are implicit
(the KKT system at the solution), so each costs the solve plus a few small linear solves.
Writes ``benchmarks/results/gradients.md``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
from _machine import machine, write_result

import smoothcurve as sc

SEG = sc.Segment()
LEANING = (jnp.array([0.164, 51.444]), sc.Obstacles.from_list([((0.223671, 0.223591), 0.179477)]))
FREE = (jnp.array([2.0, 30.0]), sc.Obstacles.from_list([((2.0, -2.0), 0.3)]))


def timed(fn, repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs)


def cases(forces, obstacles):
    q0 = sc.solve_statics(SEG, forces, obstacles).q

    def tip(F):
        return sc.solve_statics(SEG, F, obstacles, q0=q0).tip_pose

    def tip_x(v):
        seg = sc.Segment(EI=v[0], k_axial=v[1], L0=v[2], d=v[3])
        return sc.solve_statics(seg, forces, obstacles, q0=q0).tip_pose[0]

    v0 = jnp.array([SEG.EI, SEG.k_axial, SEG.L0, SEG.d])
    jit_rev, jit_grad = jax.jit(jax.jacrev(tip)), jax.jit(jax.grad(tip_x))
    jit_solve = jax.jit(tip)
    return {
        "solve": lambda: sc.solve_statics(SEG, forces, obstacles, q0=q0).tip_pose,
        "jacfwd (tip wrt forces, 3 x 2)": lambda: jax.jacfwd(tip)(forces),
        "jacrev (tip wrt forces, 3 x 2)": lambda: jax.jacrev(tip)(forces),
        "grad (tip x wrt EI, k_axial, L0, d)": lambda: jax.grad(tip_x)(v0),
        "compliance (3 x 3, contact-adapted: the default)": lambda: sc.compliance(
            SEG, q0, forces, obstacles
        ),
        "compliance (3 x 3, global model)": lambda: sc.compliance(
            SEG, q0, forces, obstacles, model="global"
        ),
        "jit(solve)": lambda: jit_solve(forces),
        "jit(jacrev) (tip wrt forces)": lambda: jit_rev(forces),
        "jit(grad) (tip x wrt module parameters)": lambda: jit_grad(v0),
    }


def compliance_on_the_rod(h: float = 1e-3) -> list[str]:
    """Both models' tip compliance of the leaning example against central differences (step
    ``h`` [N]) of the exact rod under a dead tip force: the force columns only (the rod takes
    no tip couple)."""
    import numpy as np

    from smoothcurve.reference import exact_rod

    forces, obstacles = LEANING
    sol = sc.solve_statics(SEG, forces, obstacles)
    L, couple = float(sol.q[-1]), float(SEG.d) * float(forces[1] - forces[0])
    circle = [(np.asarray(obstacles.centers[0]), float(obstacles.radii[0]))]
    base = exact_rod(L, float(SEG.EI), couple, obstacles=circle)
    cols = []
    for i in range(2):
        tips = []
        for sgn in (1.0, -1.0):
            load = np.zeros(2)
            load[i] = sgn * h
            rod = exact_rod(L, float(SEG.EI), couple, circle, loads=[(L, load)], guess=base)
            tips.append(np.asarray(rod.tip_pose))
        cols.append((tips[0] - tips[1]) / (2 * h))
    fd = np.stack(cols, axis=1)
    lines = [
        "",
        "## The tip compliance against the exact rod",
        "",
        f"The leaning example's d(tip pose)/d(Fx, Fy) against central differences (h = {h} N) "
        "of the exact rod (`reference.exact_rod`) under a dead tip force; the largest entry's "
        "error relative to the largest entry, and the asymmetry max |C - C^T| / max |C| of the "
        "3 x 3 matrix.",
        "",
        "| model | error against the rod | asymmetry |",
        "|---|---|---|",
    ]
    for model in ("contact-adapted", "global"):
        C = sc.compliance(SEG, sol.q, forces, obstacles, model=model)
        err = np.abs(C[:, :2] - fd).max() / np.abs(fd).max()
        asym = np.abs(C - C.T).max() / np.abs(C).max()
        lines.append(f"| {model} | {err:.1e} | {asym:.1e} |")
        print(lines[-1], flush=True)
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    lines = [
        "# Statics derivatives against the statics solve",
        "",
        f"Machine: {machine()}, float64. Command: `python benchmarks/gradients.py --repeats "
        f"{args.repeats}`. Median of {args.repeats} calls after a first (compiling) call; "
        "'x solve' is the median against the same scene's eager solve. The first rows are "
        "called eagerly (outside `jit`), as a user would; the solve's program is compiled "
        "before the table (by the warm start's solve), so its first call is already fast. "
        "Eager reverse mode (`jacrev`, `grad`) pays a fixed ~50 ms of JAX tracing and "
        "transposition on each call; the `jit(...)` rows compile the whole derivative once.",
        "",
        "| scene | call | first call [s] | median [ms] | x solve |",
        "|---|---|---|---|---|",
    ]
    for scene, (forces, obstacles) in (("leaning on the obstacle", LEANING), ("free arc", FREE)):
        base = None
        for name, fn in cases(forces, obstacles).items():
            first, med = timed(fn, args.repeats)
            base = med if base is None else base
            lines.append(f"| {scene} | {name} | {first:.2f} | {med * 1e3:.2f} | {med / base:.2f} |")
            print(lines[-1], flush=True)
    lines += compliance_on_the_rod()
    write_result("gradients.md", lines)


if __name__ == "__main__":
    main()

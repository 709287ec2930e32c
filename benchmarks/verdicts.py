"""Issue 20's cases: is "solved" physically right, at every scale?

    python benchmarks/verdicts.py [--starts 64]

1. A target made with a fake contact force that touches nothing (the review's case 1).
2. The built-in example at three sizes (lengths x a, forces x b): the same verdicts.
3. The planted suite: how close the solved starts' contacts come to the tolerances, and, for
   every scenario whose plan fails verification, whether any solved start holds.

Writes ``benchmarks/results/verdicts.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np
from _machine import machine, write_result
from planning_suite import load_or_build

import smoothcurve as sc
from smoothcurve.io.config import example_path, load_problem
from smoothcurve.planning.plan import _solved_by_cost, _summarise_as

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))
from helpers import newton_static  # noqa: E402


def floating_case():
    seg = sc.Segment()
    forces = np.array([10.0, 30.0])
    L = 1.0 + forces.sum() / 300.0
    q = newton_static(seg, forces, [0.05 * 20 * L, 0, 0, L], contacts=([0.5], [3.0]))
    p, phi = np.asarray(sc.point(seg, q, 0.5)), float(sc.heading(seg, q, 0.5))
    centre = p + 2.0 * np.array([np.cos(phi), np.sin(phi)])  # surface 1.5 m along the tangent
    return sc.PlanningProblem(seg, np.asarray(sc.tip_pose(seg, q)), [(tuple(centre), 0.5)])


def scaled_example(a, b):
    base, _ = load_problem(example_path("behind_obstacle"))
    seg = sc.Segment(EI=a * a * b, k_axial=300.0 * b / a, L0=a, d=0.05 * a)
    c, r = np.asarray(base.obstacles.centers[0]) * a, float(base.obstacles.radii[0]) * a
    target = np.asarray(base.target) * np.array([a, a, 1.0])
    return sc.PlanningProblem(
        seg, target, [(tuple(c), r)], force_max=60.0 * b, contact_force_max=20.0 * b
    )


def counts(r):
    return ", ".join(
        f"{sc.PlanStatus(s).name.lower()} {int(n)}"
        for s, n in enumerate(np.bincount(r.starts["status"], minlength=7))
        if n
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", type=int, default=64)
    args = ap.parse_args()
    n = args.starts
    lines = [
        f"# Verdicts (issue 20), {n} starts",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/verdicts.py --starts {n}`.",
        "",
        "## 1. A force that touches nothing",
        "",
    ]
    r = sc.plan(floating_case(), jax.random.key(0), n, model="global")
    lines += [
        f"Plan status `{r.status.name.lower()}`, {r.n_solved}/{n} starts solved ({counts(r)}); "
        f"best tip error {r.position_error:.3g} m.",
        "",
        "## 2. The example at three sizes",
        "",
        "| lengths x | forces x | status | starts solved | verification holds | statuses "
        "as at x1 | forces / b - forces at x1 [N] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    ref = None
    for a, b in [(1.0, 1.0), (1e-3, 1e-4), (10.0, 1e3)]:
        r = sc.plan(scaled_example(a, b), jax.random.key(0), n, model="global")
        ref = ref or r
        same = bool(np.array_equal(r.starts["status"], ref.starts["status"]))
        diff = float(np.max(np.abs(r.forces / b - ref.forces)))
        holds = r.verification is not None and r.verification.holds
        lines.append(
            f"| {a:g} | {b:g} | {r.status.name.lower()} | {r.n_solved} | {holds} | {same} | "
            f"{diff:.1e} |"
        )
    suite, _ = load_or_build(20, 0)
    gaps, angles, failed = [], [], []
    for i, s in enumerate(suite):
        r = sc.plan(s.problem, jax.random.key(i), n, model="global")
        ok = r.starts["status"] == sc.PlanStatus.SOLVED
        act = r.starts["contact_active"][ok]
        gaps += list(np.abs(r.starts["contact_gap"][ok][act]) / float(s.problem.segment.L0))
        angles += list(r.starts["contact_angle"][ok][act])
        if r.status == sc.PlanStatus.VERIFICATION_FAILED:
            order = _solved_by_cost(r.starts)
            checks = sc.verify_many([_summarise_as(r, int(j)) for j in order])
            failed.append((i, len(order), sum(v.holds for v in checks), r.verification.reason))
    lines += [
        "",
        "## 3. The planted suite (20 scenarios)",
        "",
        f"Active contacts of the solved starts: {len(gaps)}; largest |gap| "
        f"{max(gaps):.2e} L0 (tolerance {sc.Tolerances().contact_gap:g}), largest angle between "
        f"force and outward normal {max(angles):.2e} rad (tolerance "
        f"{sc.Tolerances().contact_angle:g}).",
        "",
        "| scenario | solved starts | of these, held by the statics | the plan's reason |",
        "| --- | --- | --- | --- |",
    ]
    lines += [f"| {i} | {k} | {h} | {reason} |" for i, k, h, reason in failed]
    write_result("verdicts.md", lines)


if __name__ == "__main__":
    main()

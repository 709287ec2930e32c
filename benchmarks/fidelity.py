"""Fidelity on the exact elastic rod (issue 19): how far a plan's forces put the real rod's tip.

    python benchmarks/fidelity.py [--scenarios 20] [--starts 64]

For the built-in example and the planted one-module suite (benchmarks/planning_suite.py's), it
plans with the global model (n = 3) and with the contact-adapted model
(``plan(..., model="contact-adapted")``), applies each plan's forces to the exact rod
(:func:`smoothcurve.reference.exact_rod`, SciPy) and reports the rod's tip distance from the
target in L0, the plan's status, solve and compile times. It does so for two sets of targets:

- "model-planted": the suite's targets, planted with the global model's equilibrium of the
  planted forces (what the planner has always been scored on);
- "rod-planted": the same forces' equilibrium in the contact-adapted model, which is the exact
  rod's to about 1e-5 L0 (this script measures it too), so that every target is one the real
  rod reaches within the actuator bounds.

Writes ``benchmarks/results/fidelity.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
from _machine import machine, write_result
from planning_suite import load_or_build, rod_planted

import smoothcurve as sc
from smoothcurve.contact import adapted as _adapted
from smoothcurve.io.config import example_path
from smoothcurve.planning.result import Contact
from smoothcurve.planning.verify import exact_rod_check
from smoothcurve.reference import exact_rod

HERE = Path(__file__).parent


def run(problem, key, starts, model):
    r = sc.plan(problem, key, starts, model=model)
    rod = r.verification.exact_rod if r.verification is not None else None
    dev = np.nan
    if r.status.name == "SOLVED" and rod and "tip_deviation_m" in rod:
        dev = rod["tip_deviation_m"] / float(np.sum(problem.segment.L0))
    return r, dev


def row(r, dev):
    return (r.status.name, dev, r.solve_s, r.position_error, r.heading_error)


def summary(rows, label):
    planted = [r for r in rows if r[0] != "UNPLANTED"]
    devs = np.array([r[1] for r in planted])
    solved = sum(r[0] == "SOLVED" for r in planted)
    ok = np.isfinite(devs)
    held = int(np.sum(devs[ok] <= 1e-3))
    med = float(np.median(devs[ok])) if ok.any() else np.nan
    worst = float(np.max(devs[ok])) if ok.any() else np.nan
    t = float(np.median([r[2] for r in planted]))
    pos = 1e3 * float(np.median([r[3] for r in planted]))
    head = float(np.median([r[4] for r in planted]))
    n = f"{len(planted)}" + ("" if len(planted) == len(rows) else f" (of {len(rows)})")
    return (
        f"| {label} | {n} | {solved} | {held} | {med:.1e} | {worst:.1e} | {pos:.3f} | "
        f"{head:.1e} | {t:.2f} |"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--starts", type=int, default=64)
    args = ap.parse_args()
    suite, path = load_or_build(args.scenarios, 0)
    lines = [
        "# Fidelity on the exact elastic rod (issue 19)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/fidelity.py --scenarios "
        f"{args.scenarios} --starts {args.starts}`. Planted suite: `{path.name}`. The exact rod:"
        " `smoothcurve.reference.exact_rod` (shooting, SciPy). Deviation = |rod tip - target| /"
        " L0 for solved plans; 'holds' = deviation <= 1e-3 L0.",
        "",
    ]
    compile_s = {}
    plant_s = []
    table = {}
    rod_gap = []
    for model in ("global", "contact-adapted"):
        for targets in ("model-planted", "rod-planted"):
            rows = []
            for i, s in enumerate(suite):
                problem = s.problem
                if targets == "rod-planted":
                    t0 = time.perf_counter()
                    problem, ref = rod_planted(s)
                    plant_s.append(time.perf_counter() - t0)
                    if problem is None:
                        print(model, targets, i, "the adapted statics did not solve", flush=True)
                        rows.append(("UNPLANTED", np.nan, np.nan, np.nan, np.nan))
                        continue
                    if model == "global":
                        rod = exact_rod_check(
                            sc.PlanResult(
                                problem=problem, status=sc.PlanStatus.SOLVED, best=0,
                                forces=np.asarray(s.forces), q=np.asarray(s.q),
                                contacts=[Contact(float(ref.contact_sigma[0]),
                                                  float(ref.contact_force[0]), 0)],
                                tip_pose=ref.tip_pose, position_error=0.0, heading_error=0.0,
                                n_starts=1, n_solved=1, starts={}, compile_s=0.0, solve_s=0.0,
                                contact_enabled=True,
                            )
                        )  # fmt: skip
                        rod_gap.append(rod["plan_difference_m"] / float(problem.segment.L0))
                r, dev = run(problem, jax.random.key(i), args.starts, model)
                compile_s.setdefault(model, r.compile_s)
                rows.append(row(r, dev))
                print(model, targets, i, r.status.name, f"{dev:.2e}", flush=True)
            table[(model, targets)] = rows
    lines += [
        "## Planted one-module suite",
        "",
        "| model, targets | planted | solved | holds on the rod | median deviation / L0 | worst | "
        "median tip error in the model [mm] | median heading error [rad] | median solve [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (model, targets), rows in table.items():
        lines.append(summary(rows, f"{model}, {targets}"))
    lines += [
        "",
        f"Rod-planted targets: the adapted equilibrium of the planted forces is within a median "
        f"{np.median(rod_gap):.1e} L0 (worst {np.max(rod_gap):.1e}) of the exact rod's.",
        "",
        "Compile [s]: the global planner (starts included) "
        f"{compile_s['global']:.1f}; the contact-adapted kernels (the SQP and the checks), "
        f"measured as the first adapted statics solve of the planting, {plant_s[0]:.1f} "
        f"(later solves {np.median(plant_s[1:]):.2f} s each, the global statics included). "
        "The table's solve column is, for the contact-adapted model, the global solve plus "
        "the refinement.",
        "",
        "## The built-in examples (`smoothcurve plan --example NAME --model MODEL`)",
        "",
        "| example | model | status | tip error in the model [m] | exact rod: tip from target "
        "[m] (/ L0) | forces [N] | wall [s] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in ("behind_obstacle", "on_the_rod", "three_modules"):
        problem = sc.load_problem(example_path(name))[0]
        L0 = float(np.sum(problem.segment.L0))
        for model in ("global", "contact-adapted"):
            t0 = time.perf_counter()
            r, _ = run(problem, jax.random.key(0), args.starts, model)
            wall = time.perf_counter() - t0
            rod = r.verification.exact_rod if r.verification is not None else None
            d = rod["tip_deviation_m"] if rod and "tip_deviation_m" in rod else np.nan
            f = ", ".join(f"{v:.4f}" for v in np.asarray(r.forces).ravel())
            lines.append(
                f"| {name} | {model} | {r.status.name.lower()} | {r.position_error:.2e} | "
                f"{d:.2e} ({d / L0:.1e}) | {f} | {wall:.1f} |"
            )
            print(lines[-1], flush=True)
    # the statics of the example's forces against the exact rod (model.md §11)
    example = sc.load_problem(example_path("behind_obstacle"))[0]
    forces = np.array([0.164, 51.444])
    sol, ref = sc.solve_statics_adapted(example.segment, forces, example.obstacles)
    L = 1.0 + forces.sum() / 300.0
    centre, radius = np.asarray(example.obstacles.centers[0]), float(example.obstacles.radii[0])
    rod = exact_rod(L, 1.0, 0.05 * (forces[1] - forces[0]), obstacles=[(centre, radius)])
    lines += [
        "",
        "## The example's forces in the statics: more global modes against the adapted model",
        "",
        "The forces 0.164 N, 51.444 N (model.md §11), the forward statics of each model against "
        "the exact rod's tip. First call = compile included; warm = a second call.",
        "",
        "| model | modes | tip from the exact rod's [m] | first call [s] | warm [s] |",
        "| --- | --- | --- | --- | --- |",
    ]
    for model, n in [("global", k) for k in (3, 4, 6, 8, 10)] + [
        ("contact-adapted", k) for k in (1, 2, 3)
    ]:
        seg_n = sc.Segment(n_modes=n)
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            if model == "global":
                tip = np.asarray(sc.solve_statics(seg_n, forces, example.obstacles).tip_pose)
            else:
                tip = sc.solve_statics_adapted(seg_n, forces, example.obstacles)[1].tip_pose
            times.append(time.perf_counter() - t0)
        modes = f"{n}" if model == "global" else f"{n} + {_adapted.PIECE_EXTRA_MODES} a piece"
        lines.append(
            f"| {model} | {modes} | {np.linalg.norm(tip[:2] - rod.tip_pose[:2]):.2e} | "
            f"{times[0]:.1f} | {times[1]:.3f} |"
        )
        print(lines[-1], flush=True)
    lines += [
        "",
        "The example's forces (0.164 N, 51.444 N, model.md §11) in the statics: the exact rod's "
        f"tip {np.round(rod.tip_pose, 7).tolist()}; the global model's lands "
        f"{np.linalg.norm(np.asarray(sol.tip_pose[:2]) - rod.tip_pose[:2]):.2e} m from it, the "
        f"contact-adapted model's {np.linalg.norm(ref.tip_pose[:2] - rod.tip_pose[:2]):.2e} m "
        f"(contact s/L {ref.contact_sigma[0]:.7f} against the rod's "
        f"{rod.contacts[0].s / L:.7f}; force {abs(ref.contact_force[0]):.6f} N against "
        f"{rod.contacts[0].force:.6f} N).",
    ]
    write_result("fidelity.md", lines)


if __name__ == "__main__":
    main()

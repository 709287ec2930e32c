"""The planted-scenario suite of issue 4: success rate and solve time of ``smoothcurve.plan``.

    python benchmarks/planning_suite.py [--scenarios 20] [--starts 64] [--seed 0] [--modules 1]
        [--obstacles wall | box | circle,circle | wall,circle | ...]

Builds (or reloads) the suite from a fixed seed under ``benchmarks/data/``, plans every scenario
with contact and with contact disabled, and writes ``benchmarks/results/planning_suite.md``
(``planning_suite_arm3.md`` for ``--modules 3``: an arm of three identical modules, each a third
of the reference segment with three times its k_axial, issue 12). ``--obstacles`` plants one
contact per listed kind (issue 13: "circle", "wall" a half-plane, "box"), base to tip, with
``n_contacts`` set to their number, and writes ``planning_suite_<kinds>.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np
from _machine import machine, write_result

import smoothcurve as sc
from smoothcurve._scenarios import planted_suite

HERE = Path(__file__).parent


def arm_of(modules: int):
    """The reference segment (modules = 1), or an arm of that many thirds-style modules."""
    if modules == 1:
        return sc.Segment()
    return sc.Arm.uniform(sc.Segment(L0=1.0 / modules, k_axial=300.0 * modules), modules)


def _tag(modules: int, kinds) -> str:
    tag = "" if modules == 1 else f"_arm{modules}"
    return tag + ("" if kinds is None else "_" + "-".join(kinds))


def load_or_build(n: int, seed: int, modules: int = 1, kinds=None):
    path = HERE / "data" / f"planted_suite{_tag(modules, kinds)}_seed{seed}_n{n}.json"
    suite = planted_suite(n, seed=seed, segment=arm_of(modules), kinds=kinds)
    rows = []
    for s in suite:
        row = {"target": np.asarray(s.problem.target).tolist()}
        if kinds is None:
            row["center"] = np.asarray(s.problem.obstacles.centers[0]).tolist()
            row["radius"] = float(s.problem.obstacles.radii[0])
        else:
            row["obstacles"] = s.problem.obstacles.to_json()
        row.update(
            forces=s.forces.tolist(),
            q=s.q.tolist(),
            contact_sigma=np.asarray(s.contact_sigma).tolist(),
            contact_force=np.asarray(s.contact_force).tolist(),
            arc_distance=s.arc_distance,
        )
        rows.append(row)
    path.parent.mkdir(exist_ok=True)
    if path.exists():
        saved = json.loads(path.read_text())
        if not np.allclose([r["target"] for r in saved], [r["target"] for r in rows], atol=1e-12):
            raise RuntimeError(f"{path} differs from the regenerated suite: regenerate it")
    else:
        path.write_text(json.dumps(rows, indent=1))
    return suite, path


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modules", type=int, default=1, help="modules of the arm (1: a segment)")
    ap.add_argument(
        "--obstacles",
        default=None,
        help="comma-separated kinds, one contact each (circle, wall, box)",
    )
    args = ap.parse_args()
    kinds = None if args.obstacles is None else tuple(args.obstacles.split(","))
    t0 = time.perf_counter()
    suite, path = load_or_build(args.scenarios, args.seed, args.modules, kinds)
    print(
        f"suite: {len(suite)} planted scenarios ({path}), built in {time.perf_counter() - t0:.1f} s"
    )
    rows, compile_s, verdicts, verify_s, rod = [], {}, [], [], []
    for i, s in enumerate(suite):
        r = sc.plan(s.problem, jax.random.key(i), args.starts)
        L0 = float(np.sum(s.problem.segment.L0))
        free = sc.plan(s.problem, jax.random.key(i), args.starts, contact=False)
        verdict = "-"
        if r.verification is not None:
            v = r.verification  # plan() checked up to 4 solved starts; time one check alone
            t1 = time.perf_counter()
            sc.verify(r)
            verify_s.append(time.perf_counter() - t1)
            verdict = (
                "confirmed"
                if v.holds
                else "unstable"
                if v.position_difference <= 1e-6 * L0
                else f"moved {v.position_difference:.1e} m"
            )
            verdicts.append(verdict)
            if r.status.name == "SOLVED" and v.exact_rod and "tip_deviation_m" in v.exact_rod:
                rod.append(v.exact_rod["tip_deviation_m"] / L0)
        compile_s.setdefault("contact", r.compile_s)
        compile_s.setdefault("free", free.compile_s)
        rows.append(
            (
                i,
                r.status.name,
                r.n_solved,
                r.solve_s,
                r.position_error,
                verdict,
                free.status.name,
                free.n_solved,
                free.solve_s,
            )
        )
        print(
            f"{i:3d} contact: {r.status.name:12s} {r.n_solved:3d}/{args.starts} "
            f"{r.solve_s:6.2f} s {verdict:10s} | contact off: {free.status.name:12s} "
            f"{free.n_solved:3d} {free.solve_s:6.2f} s",
            flush=True,
        )
    solved = sum(r[1] == "SOLVED" for r in rows)
    free_solved = sum(r[6] == "SOLVED" for r in rows)
    confirmed = sum(v == "confirmed" for v in verdicts)
    times = np.array([r[3] for r in rows])
    starts_frac = np.mean([r[2] / args.starts for r in rows])
    what = "" if args.modules == 1 else f", an arm of {args.modules} modules"
    if kinds is not None:
        what += f", obstacles {' + '.join(kinds)} ({len(kinds)} contacts)"
    free_penetration = sum(r[6] == "PENETRATION" for r in rows)
    lines = [
        f"# Planted planning suite ({len(rows)} scenarios{what}, {args.starts} starts, seed "
        f"{args.seed})",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/planning_suite.py --scenarios "
        f"{args.scenarios} --starts {args.starts} --seed {args.seed} --modules {args.modules}"
        + ("" if kinds is None else f" --obstacles {args.obstacles}")
        + "`.",
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| scenarios solved (contact on) | {solved}/{len(rows)} "
        f"({100 * solved / len(rows):.0f}%) |",
        f"| scenarios solved (contact off) | {free_solved}/{len(rows)} |",
        f"| contact off: plans reported as penetration | {free_penetration}/{len(rows)} |",
        f"| mean fraction of starts solved | {100 * starts_frac:.0f}% |",
        f"| median solve time per scenario (after compile) | {np.median(times):.2f} s |",
        f"| worst solve time per scenario | {times.max():.2f} s |",
        f"| plans verified (`verify` ran: the model solved them) | {len(verdicts)}/{len(rows)} |",
        f"| of these, confirmed (forward statics holds the shape, stable) = SOLVED | "
        f"{confirmed}/{len(verdicts)} |",
        f"| time per `verify` (forward statics from the plan, after its compile) | "
        f"{np.median(verify_s[1:] or verify_s):.3f} s median |",
        "| exact elastic rod: tip from the target, solved plans (median, worst) | "
        + (f"{np.median(rod):.1e} L0, {np.max(rod):.1e} L0 |" if rod else "not run |"),
        f"| compile time (contact on, once) | {compile_s['contact']:.1f} s |",
        f"| compile time (contact off, once) | {compile_s['free']:.1f} s |",
        "",
        "| # | contact on | starts solved | solve [s] | tip error [m] | verify | contact off | "
        "starts solved | solve [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, st, ns, t, e, verdict, fst, fns, ft in rows:
        lines.append(
            f"| {i} | {st.lower()} | {ns} | {t:.2f} | {e:.1e} | {verdict} | {fst.lower()} | {fns} "
            f"| {ft:.2f} |"
        )
    print("\n".join(lines[:18]))
    write_result(f"planning_suite{_tag(args.modules, kinds)}.md", lines, echo=False)


if __name__ == "__main__":
    main()

"""The planted-scenario suite of issue 4: success rate and solve time of ``smoothcurve.plan``.

    python benchmarks/planning_suite.py [--scenarios 20] [--starts 64] [--seed 0] [--modules 1]
        [--n-modes 3] [--model global | contact-adapted] [--targets model | rod]
        [--obstacles wall | box | circle,circle | wall,circle | ...] [--no-contact-off]

Builds (or reloads) the suite from a fixed seed under ``benchmarks/data/``, plans every scenario
with contact and with contact disabled, and writes ``benchmarks/results/planning_suite.md``
(``planning_suite_arm3.md`` for ``--modules 3``: an arm of three identical modules, each a third
of the reference segment with three times its k_axial, issue 12). ``--obstacles`` plants one
contact per listed kind (issue 13: "circle", "wall" a half-plane, "box"), base to tip, with
``n_contacts`` set to their number, and writes ``planning_suite_<kinds>.md``.

``--targets rod`` (one module, one circle) moves each target to the equilibrium of its planted
forces on the real rod (the contact-adapted statics, within about 1e-5 L0 of the exact rod's),
so that every target is one the rod reaches; a scenario whose forces have no such equilibrium
is reported as unplanted. ``--model`` is the model it is planned with (default global; its
targets are planted in the global model). Both add to the file's name (``_rod``, ``_adapted``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _machine import machine, write_result

import smoothcurve as sc
from smoothcurve.contact import adapted as _adapted
from smoothcurve.testing.scenarios import planted_suite

HERE = Path(__file__).parent


def arm_of(modules: int, n_modes: int = 3):
    """The reference segment (modules = 1), or an arm of that many thirds-style modules, with
    n_modes curvature modes per module."""
    if modules == 1:
        return sc.Segment(n_modes=n_modes)
    seg = sc.Segment(L0=1.0 / modules, k_axial=300.0 * modules, n_modes=n_modes)
    return sc.Arm.uniform(seg, modules)


def _tag(modules: int, kinds, n_modes: int = 3) -> str:
    tag = "" if modules == 1 else f"_arm{modules}"
    tag += "" if n_modes == 3 else f"_n_modes{n_modes}"
    return tag + ("" if kinds is None else "_" + "-".join(kinds))


def load_or_build(n: int, seed: int, modules: int = 1, kinds=None, n_modes: int = 3):
    """The suite, planted with the model it is planned with (n_modes included: a target planted
    at one n_modes is in general not a pose the model reaches at another)."""
    tag = _tag(modules, kinds, n_modes)
    path = HERE / "data" / f"planted_suite{tag}_seed{seed}_n{n}.json"
    suite = planted_suite(n, seed=seed, segment=arm_of(modules, n_modes), kinds=kinds)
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


def rod_planted(s):
    """The scenario's problem with its target moved to the adapted equilibrium of its planted
    forces (None when that statics does not solve), and that equilibrium."""
    p = s.problem
    contacts = [
        (0, float(c), float(f), 0)
        for c, f in zip(np.atleast_1d(s.contact_sigma), np.atleast_1d(s.contact_force), strict=True)
        if abs(f) > 0
    ]
    ref = _adapted.refine_statics(p.segment, np.asarray(s.forces)[None], p.obstacles, s.q, contacts)
    if not ref.residual < 1e-10:
        return None, ref
    return dataclasses.replace(p, target=jnp.asarray(ref.tip_pose)), ref


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modules", type=int, default=1, help="modules of the arm (1: a segment)")
    ap.add_argument("--n-modes", type=int, default=3, help="curvature modes per module")
    ap.add_argument(
        "--model",
        default="global",
        help="curvature model the suite is planned with",
    )
    ap.add_argument(
        "--targets",
        choices=("model", "rod"),
        default="model",
        help="targets planted in the global model (default) or on the real rod",
    )
    ap.add_argument(
        "--obstacles",
        default=None,
        help="comma-separated kinds, one contact each (circle, wall, box)",
    )
    ap.add_argument(
        "--no-contact-off",
        action="store_true",
        help="plan with contact only (the contact-off columns read 'not run')",
    )
    args = ap.parse_args()
    kinds = None if args.obstacles is None else tuple(args.obstacles.split(","))
    if args.targets == "rod" and (args.modules != 1 or kinds is not None):
        ap.error("--targets rod plants one module against one circle (no --modules, --obstacles)")
    t0 = time.perf_counter()
    suite, path = load_or_build(args.scenarios, args.seed, args.modules, kinds, args.n_modes)
    print(
        f"suite: {len(suite)} planted scenarios ({path}), built in {time.perf_counter() - t0:.1f} s"
    )
    rows, compile_s, verdicts, verify_s, rod, unplanted = [], {}, [], [], [], []
    for i, s in enumerate(suite):
        problem = s.problem
        if args.targets == "rod":
            problem, _ = rod_planted(s)
            if problem is None:
                unplanted.append(i)
                print(f"{i:3d} unplanted: no equilibrium of its forces on the rod", flush=True)
                continue
        r = sc.plan(problem, jax.random.key(i), args.starts, model=args.model)
        L0 = float(np.sum(problem.segment.L0))
        free = None
        if not args.no_contact_off:
            free = sc.plan(problem, jax.random.key(i), args.starts, contact=False, model="global")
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
        if free is not None:
            compile_s.setdefault("free", free.compile_s)
        rows.append(
            (
                i,
                r.status.name,
                r.n_solved,
                r.solve_s,
                r.position_error,
                verdict,
                "NOT_RUN" if free is None else free.status.name,
                0 if free is None else free.n_solved,
                np.nan if free is None else free.solve_s,
            )
        )
        print(
            f"{i:3d} contact: {r.status.name:12s} {r.n_solved:3d}/{args.starts} "
            f"{r.solve_s:6.2f} s {verdict:10s} | contact off: {rows[-1][6]:12s} "
            f"{rows[-1][7]:3d} {rows[-1][8]:6.2f} s",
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

    def off(count):
        return "not run" if args.no_contact_off else f"{count}/{len(rows)}"

    held = sum(d <= 1e-3 for d in rod)
    starts_note = f" (in the {args.model} model)"
    if args.targets == "rod":
        what += f", targets planted on the rod ({len(unplanted)} of {len(suite)} unplanted)"
    if args.model != "global":
        what += f", planned with the {args.model} model"
    lines = [
        f"# Planted planning suite ({len(rows)} scenarios{what}, {args.starts} starts, seed "
        f"{args.seed})",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/planning_suite.py --scenarios "
        f"{args.scenarios} --starts {args.starts} --seed {args.seed} --modules {args.modules}"
        + ("" if kinds is None else f" --obstacles {args.obstacles}")
        + ("" if args.n_modes == 3 else f" --n-modes {args.n_modes}")
        + ("" if args.model == "global" else f" --model {args.model}")
        + ("" if args.targets == "model" else f" --targets {args.targets}")
        + (" --no-contact-off" if args.no_contact_off else "")
        + "`.",
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| scenarios solved (contact on) | {solved}/{len(rows)} "
        f"({100 * solved / len(rows):.0f}%) |",
        f"| scenarios solved (contact off) | {off(free_solved)} |",
        f"| contact off: plans reported as penetration | {off(free_penetration)} |",
        f"| mean fraction of starts solved{starts_note} | {100 * starts_frac:.0f}% |",
        f"| median solve time per scenario (after compile) | {np.median(times):.2f} s |",
        f"| worst solve time per scenario | {times.max():.2f} s |",
        f"| plans verified (`verify` ran: the model solved them) | {len(verdicts)}/{len(rows)} |",
        f"| of these, confirmed (forward statics holds the shape, stable) = SOLVED | "
        f"{confirmed}/{len(verdicts)} |",
        f"| time per `verify` (forward statics from the plan, after its compile) | "
        f"{np.median(verify_s[1:] or verify_s):.3f} s median |",
        "| exact elastic rod: tip from the target, solved plans (median, worst) | "
        + (f"{np.median(rod):.1e} L0, {np.max(rod):.1e} L0 |" if rod else "not run |"),
        "| of the scenarios, solved and holding on the exact rod (within 1e-3 L0) | "
        + (f"{held}/{len(rows)} ({100 * held / max(len(rows), 1):.0f}%) |" if rod else "not run |"),
        f"| compile time (contact on, once) | {compile_s['contact']:.1f} s |",
        "| compile time (contact off, once) | "
        + (f"{compile_s['free']:.1f} s |" if "free" in compile_s else "not run |"),
        "",
        "| # | contact on | starts solved | solve [s] | tip error [m] | verify | contact off | "
        "starts solved | solve [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, st, ns, t, e, verdict, fst, fns, ft in rows:
        lines.append(
            f"| {i} | {st.lower()} | {ns} | {t:.2f} | {e:.1e} | {verdict} | {fst.lower()} | {fns} "
            + ("| - |" if np.isnan(ft) else f"| {ft:.2f} |")
        )
    print("\n".join(lines[:18]))
    tag = _tag(args.modules, kinds, args.n_modes)
    tag += ("_rod" if args.targets == "rod" else "") + (
        "" if args.model == "global" else "_adapted"
    )
    write_result(f"planning_suite{tag}.md", lines, echo=False)


if __name__ == "__main__":
    main()

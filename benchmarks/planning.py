"""Issues 6 and 12: smoothcurve's batched planner against SciPy SLSQP and IPOPT (CasADi) on one
suite, for one segment or an arm of M modules.

    python benchmarks/planning.py [--scenarios 20] [--starts 16,64,256] [--seed 0]
        [--methods smoothcurve,slsqp,slsqp-fd,ipopt] [--fd-starts 16,64,256]
        [--max-seconds-per-scenario 120] [--modules 1]

Every method solves the same formulation of ``smoothcurve.planning.plan`` (least-squares objective
|r(z)|^2 from ``_residual``, ``_equalities`` = 0, ``_inequalities`` <= 0, ``_bounds``), from the
same initial guesses (``_initial_guesses`` with ``jax.random.key(i)`` for scenario i, as
``benchmarks/planning_suite.py`` passes to ``plan``), in the same two stages (``_STAGES``:
heuristics on with slack bound 1, then heuristics off with slack bound 0, the second from the
first's result). Every candidate is judged by the same ``_assess`` (exact non-penetration,
equilibrium, contact validity, tip error). A scenario is solved by a method if any start is.

- smoothcurve: ``plan`` (one jitted vmap over the starts); compile time is reported apart.
- slsqp: ``scipy.optimize.minimize(method="SLSQP")``, values and exact Jacobians from jitted
  JAX (``jax.jacfwd``), one start after another.
- slsqp-fd: the same with SciPy's finite-difference gradients (as fmincon's default).
- ipopt: IPOPT through CasADi, the formulation rewritten in CasADi SX (exact derivatives and
  exact Hessian by CasADi's AD); checked against the JAX functions at random points first.

Sequential methods run every start (the wall time is that of all starts; the time to the first
solved start is reported too) unless the per-scenario cap is hit, which marks the row capped.
The suite is ``benchmarks/planning_suite.py``'s (``--modules M``: its arm of M modules).
Writes ``benchmarks/results/planning.md`` and ``benchmarks/results/planning_success_vs_time.png``
(``planning_arm3.md`` and ``planning_arm3_success_vs_time.png`` for ``--modules 3``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import namedtuple
from pathlib import Path

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np
from _machine import machine
from planning_suite import load_or_build
from scipy.optimize import Bounds, minimize

import smoothcurve as sc
from smoothcurve.model import body
from smoothcurve.model.basis import bending_weights, gauss_legendre01, heading_basis
from smoothcurve.planning.assess import assess_candidate
from smoothcurve.planning.formulation import (
    check_panels,
    equalities,
    inequalities,
    plan_residual,
    variable_bounds,
)
from smoothcurve.planning.plan import PlanStatus, Tolerances
from smoothcurve.planning.solve import STAGES
from smoothcurve.planning.starts import _initial_guesses

HERE = Path(__file__).parent
METHODS = ("smoothcurve", "slsqp", "slsqp-fd", "ipopt")
LABELS = {
    "smoothcurve": "smoothcurve plan (batched AL-LM, JAX)",
    "slsqp": "SciPy SLSQP, exact JAX Jacobians",
    "slsqp-fd": "SciPy SLSQP, finite differences",
    "ipopt": "IPOPT via CasADi, exact derivatives",
}
TOL = Tolerances()

# --- the JAX formulation, jitted once for all scenarios (equal shapes) ---------------------------

Stats = namedtuple("Stats", "objective outer_steps")
SolLike = namedtuple("SolLike", "x stats result")


def _obj(z, p):
    r = plan_residual(z, p)
    return jnp.dot(r, r)


def _neg_ineq(z, p):
    return -inequalities(z, p)


obj_jit = jax.jit(_obj)
grad_jit = jax.jit(jax.jacfwd(_obj))
eq_jit = jax.jit(equalities)
eq_jac_jit = jax.jit(jax.jacfwd(equalities))
ineq_jit = jax.jit(_neg_ineq)
ineq_jac_jit = jax.jit(jax.jacfwd(_neg_ineq))
residual_jit = jax.jit(plan_residual)


@jax.jit
def assess_status(problem, x, objective, result, steps):
    """The planner's own check of one candidate (objective is |r|^2 / 2, as the planner's)."""
    return assess_candidate(problem, SolLike(x, Stats(objective, steps), result), TOL)["status"]


def params(problem, h):
    return (problem, {"heuristics": jnp.asarray(h, dtype=float)})


def judge(problem, z, p_final, result, steps) -> int:
    z = jnp.asarray(z, dtype=float)
    objective = 0.5 * obj_jit(z, p_final)
    return int(assess_status(problem, z, objective, jnp.asarray(result), jnp.asarray(steps)))


# --- SciPy SLSQP ---------------------------------------------------------------------------------


def slsqp_start(problem, z0, exact: bool):
    z = np.asarray(z0, dtype=float)
    result, steps = 0, 0
    for h, y_max in STAGES:
        lo, hi = (np.asarray(b) for b in variable_bounds(problem, True, y_max))
        z = np.clip(z, lo, hi)
        p = params(problem, h)
        eq = {"type": "eq", "fun": lambda x, p=p: np.asarray(eq_jit(x, p))}
        ineq = {"type": "ineq", "fun": lambda x, p=p: np.asarray(ineq_jit(x, p))}
        if exact:
            eq["jac"] = lambda x, p=p: np.asarray(eq_jac_jit(x, p))
            ineq["jac"] = lambda x, p=p: np.asarray(ineq_jac_jit(x, p))
        try:
            res = minimize(
                lambda x, p=p: float(obj_jit(x, p)),
                z,
                jac=(lambda x, p=p: np.asarray(grad_jit(x, p))) if exact else None,
                method="SLSQP",
                bounds=Bounds(lo, hi),
                constraints=[eq, ineq],
                options={"ftol": 1e-12, "maxiter": 200},
            )
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            return z, p, 99, steps
        z, result, steps = res.x, int(res.status), steps + int(res.nit)
    return z, p, result, steps


# --- IPOPT via CasADi ----------------------------------------------------------------------------


def heading_basis_coefficients(n: int) -> list[np.ndarray]:
    """Power-series coefficients (in sigma, low first) of b_k = int_0^sigma P~_{k-1}, k = 1..n."""
    P = np.polynomial.Polynomial
    shift = P([-1.0, 2.0])  # x = 2 sigma - 1
    coefs = []
    for k in range(1, n + 1):
        e = np.zeros(k)
        e[-1] = 1.0
        legendre_k = P(np.polynomial.legendre.leg2poly(e))(shift)
        coefs.append(legendre_k.integ(lbnd=0.0).coef)
    if n == 3:  # the report's closed forms: sigma, sigma^2 - sigma, 2 sigma^3 - 3 sigma^2 + sigma
        closed = [[0, 1], [0, -1, 1], [0, 1, -3, 2]]
        for c, d in zip(coefs, closed, strict=True):
            assert np.allclose(np.pad(c, (0, 4 - len(c))), np.pad(d, (0, 4 - len(d)))), (c, d)
    s = np.linspace(0, 1, 7)
    ref = np.asarray(heading_basis(n, jnp.asarray(s)))
    mine = np.stack([np.polynomial.polynomial.polyval(s, c) for c in coefs])
    scale = max(1.0, max(np.abs(c).sum() for c in coefs))  # the power series' rounding grows
    assert np.max(np.abs(ref - mine)) < 1e-13 * scale  # with its coefficients (n = 12: ~1e6)
    return coefs


def _horner(coef, s):
    acc = float(coef[-1])
    for c in coef[-2::-1]:
        acc = acc * s + float(c)
    return acc


class CasadiModel:
    """The planning formulation in CasADi SX for a segment or an arm of M modules, one obstacle;
    p = [h, target (3), centre (2), radius, force_max (M), contact_force_max]. The body,
    weights, n_contacts and n_check are fixed.

    An arm is the chain of model.md §8, written out: module j's local point
    L_j sigma int_0^1 (cos, sin) phi_j(sigma t) dt is turned by the sum of the earlier modules'
    alpha_1 and moved to the earlier modules' composed tip. A contact's arm coordinate c picks
    its module with floor (the JAX ``Arm.locate``) through ``if_else``."""

    def __init__(self, problem, dense_checks: int | None = None, witnesses: int = 0):
        """``dense_checks``: check points per module instead of the planner's panels.
        ``witnesses``: that many more gap rows, each at an arm coordinate given as a trailing
        parameter (the caller moves them to the backbone's gap minimum between solves: the
        JAX witness rows, whose argmin has no smooth form)."""
        seg, w = problem.segment, problem.weights
        if problem.obstacles.count != 1:
            raise ValueError("the CasADi model handles exactly one obstacle")
        m, n, self.n_check = problem.n_contacts, seg.n_modes, problem.n_check
        M = body.n_modules(seg)
        self.m, self.n, self.M = m, n, M
        EI, k_ax, L0s, d = (
            np.atleast_1d(np.asarray(getattr(seg, f), dtype=float))
            for f in ("EI", "k_axial", "L0", "d")
        )
        L0 = float(L0s.sum())  # the length scale of the formulation (body.length_scale)
        moment_scale = float(EI.max()) / L0  # body.moment_scale
        coefs = heading_basis_coefficients(n)
        t, wq = gauss_legendre01(seg.n_nodes)
        a = 2 * M
        nz = a + 3 * m + M * n
        z = ca.SX.sym("z", nz)
        p = ca.SX.sym("p", 8 + M + witnesses)
        h, target, centre, radius = p[0], p[1:4], p[4:6], p[6]
        fmax, cfmax = p[7 : 7 + M], p[7 + M]
        u, f, c = z[0:a], z[a : a + m], z[a + m : a + 2 * m]
        y = z[a + 2 * m : a + 3 * m]
        alpha_cols = list(range(a + 3 * m, nz))
        alpha = [[z[a + 3 * m + j * n + k] for k in range(n)] for j in range(M)]
        forces = [(u[2 * j] * fmax[j], u[2 * j + 1] * fmax[j]) for j in range(M)]
        L = [L0s[j] + (forces[j][0] + forces[j][1]) / k_ax[j] for j in range(M)]

        def rot(theta, v):
            return ca.vertcat(
                ca.cos(theta) * v[0] - ca.sin(theta) * v[1],
                ca.sin(theta) * v[0] + ca.cos(theta) * v[1],
            )

        def phi(j, s):
            return sum(alpha[j][k] * _horner(coefs[k], s) for k in range(n))

        def local_point(j, s):
            px = sum(
                float(wi) * ca.cos(phi(j, s * float(ti))) for ti, wi in zip(t, wq, strict=True)
            )
            py = sum(
                float(wi) * ca.sin(phi(j, s * float(ti))) for ti, wi in zip(t, wq, strict=True)
            )
            return L[j] * s * ca.vertcat(px, py)

        theta_base, p_base = [ca.SX(0.0)], [ca.SX.zeros(2)]
        for j in range(M - 1):
            p_base.append(p_base[j] + rot(theta_base[j], local_point(j, 1.0)))
            theta_base.append(theta_base[j] + alpha[j][0])

        def on_module(j, s):  # point [m], heading [rad] at fraction s of module j
            return p_base[j] + rot(theta_base[j], local_point(j, s)), theta_base[j] + phi(j, s)

        def at(s):  # point, heading and module length at arm coordinate s
            jc = ca.fmin(ca.fmax(ca.floor(s), 0), M - 1)
            pt, ph, Lc = ca.SX.zeros(2), ca.SX(0.0), ca.SX(0.0)
            for j in range(M):
                pj, hj = on_module(j, s - j)
                pt = ca.if_else(jc == j, pj, pt)
                ph = ca.if_else(jc == j, hj, ph)
                Lc = ca.if_else(jc == j, L[j], Lc)
            return pt, ph, Lc

        tip, tip_heading = on_module(M - 1, 1.0)
        dh = tip_heading - target[2]
        e = ca.vertcat(
            (tip[0] - target[0]) / L0, (tip[1] - target[1]) / L0, ca.atan2(ca.sin(dh), ca.cos(dh))
        )
        W = ca.DM(bending_weights(n))
        r_eq = []
        for j in range(M):
            rj = -EI[j] / L[j] * W * ca.vertcat(*alpha[j])
            rj[0] += d[j] * (forces[j][1] - forces[j][0])
            r_eq.append(rj)
        r_eq = ca.vertcat(*r_eq)
        gs, lams, dgs = [], [], []
        for i in range(m):
            pc, ph, Lc = at(c[i])
            diff = pc - centre
            dist = ca.sqrt(ca.dot(diff, diff))
            n_out = diff / dist
            normal = ca.vertcat(ca.sin(ph), -ca.cos(ph))
            gs.append(dist - radius)
            lams.append(f[i] * ca.dot(normal, n_out))
            dgs.append(Lc * ca.dot(n_out, ca.vertcat(ca.cos(ph), ca.sin(ph))))
            J = ca.jacobian(pc, z)[:, alpha_cols]
            r_eq += J.T @ (f[i] * cfmax * normal)
        if seg.follower_force:  # one module only (an Arm refuses follower_force)
            J1 = ca.jacobian(tip, z)[:, alpha_cols]
            r_eq += (forces[0][0] + forces[0][1]) * (
                J1.T @ ca.vertcat(ca.cos(alpha[0][0]), ca.sin(alpha[0][0]))
            )
        g, lam, dg = ca.vertcat(*gs), ca.vertcat(*lams), ca.vertcat(*dgs)
        residual = ca.vertcat(
            ca.DM(np.sqrt(np.asarray(w.Q, dtype=float))) * e,
            float(np.sqrt(w.R)) * u,
            h * float(np.sqrt(w.Q_c)) * g / L0,
            h * float(np.sqrt(w.beta2)) * (1.0 - lam),
            float(np.sqrt(w.beta1)) * y,
        )
        eqs = ca.vertcat(r_eq / moment_scale, f * dg / L0)
        checks, panels = [], dense_checks or check_panels(problem)
        for j in range(M):
            for k in range(1, panels + 1):
                diff = on_module(j, k / panels)[0] - centre
                checks.append(ca.sqrt(ca.dot(diff, diff)) - radius)
        for k in range(witnesses):
            diff = at(p[8 + M + k])[0] - centre
            checks.append(ca.sqrt(ca.dot(diff, diff)) - radius)
        comp = g / L0 * f
        ineqs = ca.vertcat(-ca.vertcat(*checks) / L0, -g / L0, -lam, comp - y, -comp - y)
        self.n_eq, self.n_ineq = eqs.shape[0], ineqs.shape[0]
        self.functions = ca.Function("formulation", [z, p], [residual, eqs, ineqs])
        nlp = {"x": z, "p": p, "f": ca.sumsqr(residual), "g": ca.vertcat(eqs, ineqs)}
        opts = {
            "print_time": False,
            # bound_relax_factor 0: IPOPT otherwise relaxes every bound (gap >= 0 included) by
            # 1e-8, and a contact at gap = -1e-8 L0 fails the 1e-9 L0 penetration check
            "ipopt": {
                "print_level": 0,
                "tol": 1e-10,
                "max_iter": 200,
                "sb": "yes",
                "bound_relax_factor": 0.0,
            },
        }
        self.solver = ca.nlpsol("s", "ipopt", nlp, opts)
        self.lbg = np.concatenate([np.zeros(self.n_eq), -np.inf * np.ones(self.n_ineq)])
        self.ubg = np.zeros(self.n_eq + self.n_ineq)

    @staticmethod
    def parameters(problem, h):
        o, M = problem.obstacles, body.n_modules(problem.segment)
        return np.concatenate(
            [
                [h],
                np.asarray(problem.target),
                np.asarray(o.centers[0]),
                [float(o.radii[0])],
                np.broadcast_to(np.asarray(problem.force_max, dtype=float), (M,)),
                [float(problem.contact_force_max)],
            ]
        )

    def start(self, problem, z0):
        z = np.asarray(z0, dtype=float)
        result, steps = 0, 0
        for h, y_max in STAGES:
            lo, hi = (np.asarray(b) for b in variable_bounds(problem, True, y_max))
            z = np.clip(z, lo, hi)
            sol = self.solver(
                x0=z, p=self.parameters(problem, h), lbx=lo, ubx=hi, lbg=self.lbg, ubg=self.ubg
            )
            st = self.solver.stats()
            z = np.asarray(sol["x"]).ravel()
            result = 0 if st.get("success", False) else 1
            steps += int(st.get("iter_count", 0))
        return z, params(problem, STAGES[-1][0]), result, steps


def check_casadi(model: CasadiModel, problem, rng) -> float:
    """Max |CasADi - JAX| of residual, equalities and inequalities at random z, both stages."""
    worst = 0.0
    z0s = np.asarray(_initial_guesses(problem, jax.random.key(123), 5, True))
    for z in z0s:
        z = z.copy()
        a = 2 * model.M
        z[a + 2 * model.m : a + 3 * model.m] = rng.uniform(0, 1, model.m)  # nonzero slack
        for h in (1.0, 0.0):
            r, e, g = (
                np.asarray(v).ravel() for v in model.functions(z, model.parameters(problem, h))
            )
            p = params(problem, h)
            for a, b in (
                (r, residual_jit(z, p)),
                (e, eq_jit(z, p)),
                (g, -np.asarray(ineq_jit(z, p))),
            ):
                worst = max(worst, float(np.max(np.abs(a - np.asarray(b)))))
    return worst


# --- running -------------------------------------------------------------------------------------


def run_sequential(solve_one, problem, key, n, cap):
    """One start after another: (solved, wall [s], time to first solved [s], capped, n solved)."""
    z0s = np.asarray(_initial_guesses(problem, key, n, True))
    t0 = time.perf_counter()
    first, n_solved, capped = np.nan, 0, False
    for k, z0 in enumerate(z0s):
        z, p, result, steps = solve_one(problem, z0)
        if judge(problem, z, p, result, steps) == PlanStatus.SOLVED:
            n_solved += 1
            if np.isnan(first):
                first = time.perf_counter() - t0
        if time.perf_counter() - t0 > cap and k + 1 < n:
            capped = True
            break
    return n_solved > 0, time.perf_counter() - t0, first, capped, n_solved


def warm_up(problem):
    """Compile the jitted JAX functions once (not counted in the timings)."""
    t0 = time.perf_counter()
    z = np.asarray(_initial_guesses(problem, jax.random.key(0), 1, True))[0]
    for h in (1.0, 0.0):
        p = params(problem, h)
        for fn in (obj_jit, grad_jit, eq_jit, eq_jac_jit, ineq_jit, ineq_jac_jit, residual_jit):
            jax.block_until_ready(fn(z, p))
    judge(problem, z, params(problem, 0.0), 0, 0)
    return time.perf_counter() - t0


def plot(summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for method in METHODS:
        rows = [s for s in summary if s["method"] == method]
        if not rows:
            continue
        x = [s["median"] for s in rows]
        yv = [100 * s["rate"] for s in rows]
        ax.plot(x, yv, "o-", label=LABELS[method])
        for s, xi, yi in zip(rows, x, yv, strict=True):
            ax.annotate(
                f"{s['n']}" + ("*" if s["capped"] else ""),
                (xi, yi),
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=8,
            )
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("median wall time per scenario [s] (log scale; smoothcurve without compile)")
    ax.set_ylabel("scenarios solved [%]")
    ax.set_ylim(-5, 105)
    ax.set_title("Planted suite: success vs time (labels: starts; * capped)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def ints(text):
    return [int(v) for v in text.split(",") if v]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--starts", default="16,64,256", help="start counts, comma separated")
    ap.add_argument(
        "--fd-starts", default=None, help="start counts for slsqp-fd (default --starts)"
    )
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--max-seconds-per-scenario", type=float, default=120.0)
    ap.add_argument("--modules", type=int, default=1, help="modules of the arm (1: a segment)")
    args = ap.parse_args()
    starts = ints(args.starts)
    fd_starts = ints(args.fd_starts) if args.fd_starts else starts
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        if m not in METHODS:
            raise SystemExit(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    cap = args.max_seconds_per_scenario
    command = "python " + " ".join(["benchmarks/planning.py"] + sys.argv[1:])

    # = planning_suite.py's suite (checked against its saved targets)
    suite = load_or_build(max(args.scenarios, 20), args.seed, args.modules)[0][: args.scenarios]
    problems = [s.problem for s in suite]
    what = "" if args.modules == 1 else f", an arm of {args.modules} modules"
    print(f"suite: {len(suite)} planted scenarios (seed {args.seed}{what})", flush=True)
    setup = {}
    if any(m in methods for m in ("slsqp", "slsqp-fd", "ipopt")):
        setup["jax"] = warm_up(problems[0])
    model = None
    if "ipopt" in methods:
        t0 = time.perf_counter()
        model = CasadiModel(problems[0])
        setup["ipopt"] = time.perf_counter() - t0
        rng = np.random.default_rng(0)
        diff = max(check_casadi(model, pr, rng) for pr in problems)
        print(f"CasADi vs JAX formulation: max |difference| = {diff:.2e}", flush=True)
        if diff > 1e-12:
            raise SystemExit(f"the CasADi formulation differs from JAX by {diff:.2e} > 1e-12")
        setup["casadi_check"] = diff

    solvers = {
        "slsqp": lambda pr, z0: slsqp_start(pr, z0, exact=True),
        "slsqp-fd": lambda pr, z0: slsqp_start(pr, z0, exact=False),
        "ipopt": lambda pr, z0: model.start(pr, z0),
    }
    records = {}  # (method, n) -> list of (solved, wall, first, capped, n_solved)
    compile_s = {}
    for i, problem in enumerate(problems):
        key = jax.random.key(i)
        for method in methods:
            for n in fd_starts if method == "slsqp-fd" else starts:
                if method == "smoothcurve":
                    r = sc.plan(problem, key, n, verify=False, model="global")
                    compile_s.setdefault(n, r.compile_s)
                    ok = r.status == PlanStatus.SOLVED
                    rec = (ok, r.solve_s, r.solve_s if ok else np.nan, False, r.n_solved)
                else:
                    rec = run_sequential(solvers[method], problem, key, n, cap)
                records.setdefault((method, n), []).append(rec)
                print(
                    f"{i:3d} {method:12s} {n:4d} starts: {'solved' if rec[0] else 'failed':6s} "
                    f"{rec[4]:4d} starts solved, wall {rec[1]:7.2f} s, first {rec[2]:7.2f} s"
                    + (" (capped)" if rec[3] else ""),
                    flush=True,
                )

    summary = []
    for method in methods:
        for n in fd_starts if method == "slsqp-fd" else starts:
            recs = records[(method, n)]
            wall = np.array([r[1] for r in recs])
            first = np.array([r[2] for r in recs])
            summary.append(
                dict(
                    method=method,
                    n=n,
                    solved=sum(r[0] for r in recs),
                    total=len(recs),
                    rate=np.mean([r[0] for r in recs]),
                    median=float(np.median(wall)),
                    worst=float(wall.max()),
                    first=float(np.nanmedian(first)) if np.any(np.isfinite(first)) else np.nan,
                    first_worst=float(np.nanmax(first)) if np.any(np.isfinite(first)) else np.nan,
                    starts_frac=np.mean([r[4] / n for r in recs]),
                    capped=sum(r[3] for r in recs),
                )
            )

    def fmt(v):
        return "-" if not np.isfinite(v) else f"{v:.2f}"

    lines = [
        f"# Planner comparison (issues 6, 12): {len(problems)} planted scenarios{what}, seed "
        f"{args.seed}",
        "",
        f"Machine: {machine()}. Command: `{command}`.",
        "",
        "Same formulation (`_residual`, `_equalities`, `_inequalities`, `_bounds`), same starts "
        "(`_initial_guesses` with `jax.random.key(i)` for scenario i), same two stages "
        "(`_STAGES`), every candidate judged by the planner's `_assess`. Sequential methods run "
        "their starts one after another on one process; their wall time is that of all starts "
        "(including the `_assess` call of each), the first-solved time is the elapsed time when "
        "the first start passed. smoothcurve's time is `plan(...).solve_s` (one batched call, "
        "checks included), its compile time is given apart; for smoothcurve the first-solved time "
        "is the batch time.",
        "",
        "| method | derivatives | starts | scenarios solved | mean starts solved | median wall / "
        "scenario [s] | worst wall [s] | median time to first solved [s] | worst time to first "
        "solved [s] | compile / setup [s] | capped rows |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    deriv = {
        "smoothcurve": "exact (JAX AD), Gauss-Newton",
        "slsqp": "exact (jitted `jax.jacfwd`)",
        "slsqp-fd": "SciPy finite differences",
        "ipopt": "exact (CasADi AD, exact Hessian)",
    }
    for s in summary:
        m = s["method"]
        if m == "smoothcurve":
            c = f"{compile_s[s['n']]:.1f} (compile, once per start count)"
        elif m == "ipopt":
            c = f"{setup['ipopt']:.1f} (build nlpsol, once)"
        else:
            c = f"{setup['jax']:.1f} (jit, once)"
        lines.append(
            f"| {m} | {deriv[m]} | {s['n']} | {s['solved']}/{s['total']} ({100 * s['rate']:.0f}%) "
            f"| {100 * s['starts_frac']:.0f}% | {fmt(s['median'])} | {fmt(s['worst'])} | "
            f"{fmt(s['first'])} | {fmt(s['first_worst'])} | {c} | "
            f"{s['capped'] if s['capped'] else '-'} |"
        )
    lines += [
        "",
        f"Cap for sequential methods: {cap:g} s per scenario (a capped row stopped some "
        "scenario's starts early; it counts as solved only if a start had already passed).",
    ]
    if "casadi_check" in setup:
        lines.append(
            f"CasADi formulation vs JAX at random points (residual, equalities, inequalities, "
            f"both stages, every scenario): max |difference| = {setup['casadi_check']:.1e}."
        )
    tag = "" if args.modules == 1 else f"_arm{args.modules}"
    out = HERE / "results" / f"planning{tag}.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    png = HERE / "results" / f"planning{tag}_success_vs_time.png"
    plot(summary, png)
    print("\n".join(lines))
    print(f"wrote {out} and {png}")


if __name__ == "__main__":
    main()

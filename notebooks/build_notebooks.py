"""Writes and executes the notebooks: python notebooks/build_notebooks.py [NAME ...]."""
import sys
import time
from pathlib import Path

import nbformat as nbf
from nbclient import NotebookClient


def nb(cells):
    n = nbf.v4.new_notebook()
    n.cells = [nbf.v4.new_markdown_cell(c[1]) if c[0] == "md" else nbf.v4.new_code_cell(c[1]) for c in cells]
    n.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return n

tour = [
("md", """# 01 · A tour of the Smooth Curvature Model

One planar segment: its curvature is a sum of shifted Legendre polynomials,
κ(σ) = (1/L) Σ α_k P̃_{k−1}(σ), with σ = s/L the arc fraction. The configuration is
q = [α₁ … α_n, L]. This notebook shows what each mode does, checks the constant-curvature
special case against its closed form, applies tip moments and tip loads, and compares the
n-mode model with the exact elastica (model.md §7). Lengths in m, forces in N, angles in rad."""),
("code", """import time
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import smoothcurve as sc
from smoothcurve.reference import elastica_tip

sc.enable_compilation_cache()  # the compiled statics are kept on disk for the next run

def shape_axes(ax, title):
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)"""),
("md", """## Shapes for each curvature mode
Mode k alone (α_k = 2, the others 0). Mode 1 is a circular arc; modes k ≥ 2 leave the tip
heading at zero, because b_k(1) = 0 for k ≥ 2: the tip heading is exactly α₁."""),
("code", """seg4 = sc.Segment(n_modes=4)
fig, ax = plt.subplots(figsize=(6, 4))
for k in range(4):
    q = np.zeros(5); q[k] = 2.0; q[-1] = 1.0
    pts = np.asarray(sc.backbone(seg4, q, 201))
    tip = np.asarray(sc.tip_pose(seg4, q))
    ax.plot(pts[:, 0], pts[:, 1], label=f"α{k + 1} = 2: tip heading {tip[2]:.3f} rad")
shape_axes(ax, "one mode at a time (L = 1 m)")
ax.legend(fontsize=8)
plt.show()"""),
("md", """## The constant-curvature arc is a special case
A pure tip moment M bends the segment into an exact arc: α₁ = M L / EI and α₂ = α₃ = 0, with
tip (L sin t / t, L (1 − cos t)/t) at t = M L/EI. The forward statics finds it from the
actuator forces (M = d (N_a2 − N_a1); the total force N_a also lengthens the arm)."""),
("code", """seg = sc.Segment(EI=1.0, k_axial=300.0, L0=1.0, d=0.05)
worst = 0.0
for n2 in [5.0, 20.0, 40.0, 60.0]:
    sol = sc.solve_statics(seg, [0.0, n2])
    L = 1.0 + n2 / 300.0
    t = 0.05 * n2 * L / 1.0
    exact = np.array([L * np.sin(t) / t, 2 * L * np.sin(t / 2) ** 2 / t, t])
    worst = max(worst, float(np.max(np.abs(sol.tip_pose - exact))))
    print(f"N_a2 = {n2:4.0f} N: alpha = {np.round(sol.q[:3], 12)}, L = {sol.q[3]:.6f} m")
print(f"largest difference from the exact arc: {worst:.1e}")
assert worst < 1e-10, 'the statics must reproduce the exact arc'"""),
("md", """## Tip moment and tip load
Left: increasing actuator force difference (a tip moment). Right: a dead load P pointing down
at the tip, in units of α = P L²/EI (an inextensible segment: k_axial is large)."""),
("code", """fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for n2 in [0.0, 15.0, 30.0, 45.0, 60.0]:
    sol = sc.solve_statics(seg, [0.0, n2])
    pts = np.asarray(sc.backbone(seg, sol.q, 201))
    axes[0].plot(pts[:, 0], pts[:, 1], label=f"N_a2 = {n2:.0f} N, M = {0.05 * n2:.2f} N m")
shape_axes(axes[0], "tip moment (N_a1 = 0)")
axes[0].legend(fontsize=7)
stiff = sc.Segment(EI=1.0, k_axial=1e9, L0=1.0, n_modes=6)
for a in [0.5, 1.0, 2.0, 5.0, 10.0]:
    sol = sc.solve_statics(stiff, [0.0, 0.0], loads=([1.0], [[0.0, -a]]))
    pts = np.asarray(sc.backbone(stiff, sol.q, 201))
    axes[1].plot(pts[:, 0], pts[:, 1], label=f"α = {a:g}")
shape_axes(axes[1], "dead tip load, n = 6")
axes[1].legend(fontsize=7)
plt.tight_layout()
plt.show()"""),
("md", """## The n-mode model against the exact elastica
The elastica comes from `smoothcurve.reference.elastica_tip`, a shooting solution with SciPy
that does not use the model. The tip error falls quickly with the number of modes; model.md §7
lists about 8e-7 L at α = 1 and 1e-3 L at α = 10 for n = 3."""),
("code", """alphas = [0.5, 1.0, 2.0, 3.0, 5.0, 10.0]
errors = {}
t0 = time.perf_counter()
for n in range(1, 7):
    s = sc.Segment(EI=1.0, k_axial=1e9, L0=1.0, n_modes=n)
    errors[n] = []
    for a in alphas:
        sol = sc.solve_statics(s, [0.0, 0.0], loads=([1.0], [[0.0, -a]]))
        x, y, _ = elastica_tip(a)
        errors[n].append(float(np.hypot(sol.tip_pose[0] - x, sol.tip_pose[1] - y)))
print(f"{6 * len(alphas)} forward solves in {time.perf_counter() - t0:.1f} s (compiles included)")
print("tip error / L:   " + "  ".join(f"α={a:<5g}" for a in alphas))
for n, e in errors.items():
    print(f"n = {n}:  " + "  ".join(f"{v:.1e}" for v in e))
# model.md §7: n = 3 about 8e-7 at α = 1 and 1e-3 at α = 10; constant curvature 7e-2 at α = 1
assert errors[3][1] < 2e-6 and errors[3][-1] < 2e-3 and errors[1][1] > 5e-2
assert all(errors[n + 1][-1] < errors[n][-1] for n in range(1, 6)), "more modes, smaller error"
fig, ax = plt.subplots(figsize=(6, 4))
for n, e in errors.items():
    ax.semilogy(alphas, np.maximum(e, 1e-16), "o-", label=f"n = {n}")
ax.set_xlabel("load α = P L² / EI [–]")
ax.set_ylabel("tip position error / L [–]")
ax.set_title("n-mode model vs exact elastica")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
plt.show()"""),
]

tour += [
("md", """## An arm of three modules (report Figs. 2 and 7)
`sc.Arm.uniform(module, M)` stacks M modules base to tip through rigid couplings (model.md §8).
Its configuration Q has one row [α_j1 … α_jn, L_j] per module, each in its own frame; the arc
coordinate s runs over [0, M], module j covering [j, j + 1]. Every model function, the statics
and the planner take an `Arm` where they take a `Segment`; forces are one (N_a1, N_a2) row per
module. Without an external load each module is an exact arc of angle t_j = d (N_a2 − N_a1)
L_j / EI_j, turned by the modules before it, so the tip pose is the composition of the arcs
(chords of length 2 L_j sin(t_j/2)/t_j). Under a dead tip load the arm is compared with the
exact Kirchhoff rod of the same lengths and couples (`smoothcurve.reference.exact_rod`)."""),
("code", """from smoothcurve.plotting import plot_statics
from smoothcurve.reference import exact_rod

module = sc.Segment(EI=1.0, k_axial=900.0, L0=1.0 / 3.0, d=0.05)
arm = sc.Arm.uniform(module, 3)
forces = np.array([[0.0, 20.0], [30.0, 5.0], [0.0, 40.0]])   # (N_a1, N_a2) per module [N]
free = sc.solve_statics(arm, forces)
L = 1.0 / 3.0 + forces.sum(axis=1) / 900.0                     # length condition [m]
t = 0.05 * (forces[:, 1] - forces[:, 0]) * L / 1.0             # each module's turn [rad]
chords = L * np.sinc(t / (2 * np.pi)) * np.exp(1j * (np.cumsum(t) - t / 2))
closed = np.array([chords.sum().real, chords.sum().imag, t.sum()])
print("Q (one row per module):\\n", np.round(free.q, 6))
print(f"no load: tip {np.round(free.tip_pose, 6)}, composition of arcs {np.round(closed, 6)}, "
      f"difference {np.max(np.abs(free.tip_pose - closed)):.1e}")
assert np.max(np.abs(free.tip_pose - closed)) < 1e-10, "unloaded modules are exact arcs"

load = [0.0, -2.0]                                            # dead tip load [N]
loaded = sc.solve_statics(arm, forces, loads=([3.0], [load]))
rod = exact_rod(list(loaded.q[:, -1]), [1.0] * 3, list(0.05 * (forces[:, 1] - forces[:, 0])),
                loads=[(float(loaded.q[:, -1].sum()), load)])
miss = float(np.linalg.norm(loaded.tip_pose[:2] - rod.tip_pose[:2]))
print(f"dead tip load {load} N: model tip {np.round(loaded.tip_pose[:2], 5)} m, exact rod "
      f"{np.round(rod.tip_pose[:2], 5)} m, {miss:.1e} m apart ({miss / L.sum():.1e} of the length)")
assert loaded.status == sc.StaticsStatus.SOLVED and rod.converged and miss < 1e-4 * L.sum()

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
plot_statics(arm, free, sc.Obstacles.from_list([]), ax=axes[0], title="three modules, no load")
plot_statics(arm, loaded, sc.Obstacles.from_list([]), ax=axes[1], title=f"dead tip load {load} N")
axes[1].plot(rod.points[:, 0], rod.points[:, 1], "--", color="tab:red", lw=1.5, label="exact rod")
for ax in axes:
    ax.legend(fontsize=7)
plt.tight_layout()
plt.show()"""),
("md", """Each module keeps the turn its own actuators give it, and the composition of those arcs is the
tip pose to rounding. Under the load the modules are no longer arcs; the three n = 3 modules
still sit on the exact rod to the distance printed. `smoothcurve plan --example three_modules`
plans such an arm behind an obstacle (issue 12)."""),
("md", """## Pressures: a calibrated bending module (report Fig. 6)
`smoothcurve.actuators` fits a module to bench data (here the synthetic example CSVs shipped in
`smoothcurve/examples/calibration`). With no load, the report measured the tip angle and the
lateral offset linear in the pressure difference P2 − P1, and the extension linear in the
total P1 + P2. The calibrated model shows the same: the angle is exactly linear (θ = d A (P2 −
P1) L / EI, nearly linear because L grows with P1 + P2 only), the extension is exactly linear."""),
("code", """from pathlib import Path
from smoothcurve import actuators

cal = actuators.calibrate(Path(actuators.__file__).parents[1] / "examples" / "calibration")
module = cal.module()
print(cal.summary().splitlines()[0])
print(f"A = {cal.value('area'):.4g} m^2, EI = {cal.value('EI'):.4g} N m^2, "
      f"k_axial = {cal.value('k_axial'):.4g} N/m, d = {cal.value('d'):.4g} m")
psi = actuators.psi_to_pa(1.0)
dp = np.linspace(-4.0, 4.0, 17)                      # P2 - P1 [psi] around 10 psi each
tip = np.asarray(module.tip_pose_from_pressures((10.0 - dp / 2) * psi, (10.0 + dp / 2) * psi))
total = np.linspace(0.0, 40.0, 11)                   # P1 + P2 [psi], equal pressures
ext = np.asarray(module.length_from_pressures(total / 2 * psi, total / 2 * psi)) - cal.value("L0")
fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
for ax, y, label in [(axes[0], tip[:, 2], "tip angle θ [rad]"),
                     (axes[1], 1e3 * tip[:, 1], "lateral offset z [mm]")]:
    fit = np.polyfit(dp, y, 1)
    r2 = 1 - np.sum((y - np.polyval(fit, dp)) ** 2) / np.sum((y - y.mean()) ** 2)
    ax.plot(dp, y, "o", ms=4, label=f"model, linear fit R² = {r2:.6f}")
    ax.plot(dp, np.polyval(fit, dp), "-", lw=1)
    ax.set_xlabel("P2 − P1 [psi]")
    ax.set_ylabel(label)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    print(f"{label}: R² of a straight line = {r2:.8f}")
    assert r2 > 0.9999, "report Fig. 6: linear in the pressure difference"
slope = np.polyfit(total, ext, 1)
axes[2].plot(total, 1e3 * ext, "o", ms=4)
axes[2].plot(total, 1e3 * np.polyval(slope, total), "-", lw=1,
             label=f"slope {1e3 * slope[0]:.3f} mm/psi")
axes[2].set_xlabel("P1 + P2 [psi]")
axes[2].set_ylabel("extension L − L0 [mm]")
axes[2].legend(fontsize=8)
axes[2].grid(alpha=0.3)
plt.tight_layout()
plt.show()
print(f"extension: largest deviation from the line {np.max(np.abs(ext - np.polyval(slope, total))):.1e} m")
assert np.max(np.abs(ext - np.polyval(slope, total))) < 1e-12, 'the extension is exactly linear'"""),
]

grad = [
("md", """# 02 · Gradient checks

smoothcurve gives every derivative three ways: the analytic forms of the report's Appendix C
(corrected and generalised to n modes, `smoothcurve.model.analytic`), JAX autodiff, and finite
differences. This notebook compares them across random configurations, shows where finite
differences lose accuracy, and shows how to check the gradient of your own cost."""),
("code", """import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from jax.test_util import check_grads

import smoothcurve as sc
from smoothcurve import analytic"""),
("md", """## One call: `gradient_check`
For a configuration q it returns, per derivative, the largest absolute discrepancy between
the analytic form, autodiff and central finite differences (and the size of the derivative)."""),
("code", """seg = sc.Segment(n_modes=3)
q = jnp.array([1.2, -0.7, 0.4, 1.1])
report = analytic.gradient_check(seg, q, sigma=0.6)
for name, r in report.items():
    print(f"{name:20s} analytic-autodiff {r['analytic_vs_autodiff']:.1e}   "
          f"analytic-FD {r['analytic_vs_fd']:.1e}   scale {r['scale']:.2g}")"""),
("md", """## Across random configurations
200 random q with |α_k| ≤ 2π, L in [0.5, 1.5] m, n = 1…6, σ random in [0, 1]: the
analytic Jacobian of the point P(σ) against autodiff, and both against finite differences."""),
("code", """rng = np.random.default_rng(0)
ad, fd = {}, {}
for n in range(1, 7):
    s = sc.Segment(n_modes=n)
    ad[n], fd[n] = [], []
    for _ in range(200 // 6):
        qq = np.append(rng.uniform(-2 * np.pi, 2 * np.pi, n), rng.uniform(0.5, 1.5))
        r = analytic.gradient_check(s, qq, sigma=float(rng.uniform(0, 1)))["point_jacobian"]
        ad[n].append(r["analytic_vs_autodiff"])
        fd[n].append(r["analytic_vs_fd"])
fig, ax = plt.subplots(figsize=(6, 4))
for n in ad:
    ax.semilogy(np.full(len(ad[n]), n) - 0.1, np.maximum(ad[n], 1e-18), "b.", alpha=0.5)
    ax.semilogy(np.full(len(fd[n]), n) + 0.1, np.maximum(fd[n], 1e-18), "r.", alpha=0.5)
ax.plot([], [], "b.", label="analytic vs autodiff")
ax.plot([], [], "r.", label="analytic vs central FD (h = 1e-6)")
ax.set_xlabel("number of modes n [–]")
ax.set_ylabel("max |difference| of dP/dq [m per unit of q]")
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")
plt.show()
print("largest analytic-autodiff gap:", max(max(v) for v in ad.values()))
print("largest analytic-FD gap:      ", max(max(v) for v in fd.values()))
assert max(max(v) for v in ad.values()) < 1e-12 and max(max(v) for v in fd.values()) < 1e-8"""),
("md", """## Where finite differences lose accuracy
Central differences have a truncation error ~h² and a rounding error ~ε/h: the error against
the exact (autodiff) derivative is smallest near h ≈ ε^(1/3) ≈ 6e-6 and grows on either side."""),
("code", """from smoothcurve.model.kinematics import tip_pose_unchecked

q = jnp.array([1.2, -0.7, 0.4, 1.1])
exact = np.asarray(jax.jacfwd(lambda q: tip_pose_unchecked(seg, q))(q))
steps = np.logspace(-12, -1, 45)
errs = []
for h in steps:
    cols = [(np.asarray(tip_pose_unchecked(seg, q.at[k].add(h))) - np.asarray(tip_pose_unchecked(seg, q.at[k].add(-h)))) / (2 * h)
            for k in range(4)]
    errs.append(np.max(np.abs(np.stack(cols, axis=1) - exact)))
errs = np.array(errs)
fig, ax = plt.subplots(figsize=(6, 4))
ax.loglog(steps, errs, "o-", ms=3)
ax.axvline(np.finfo(float).eps ** (1 / 3), color="0.5", ls="--", label="ε^(1/3)")
ax.set_xlabel("finite-difference step h [units of q]")
ax.set_ylabel("max |FD - autodiff| of the tip Jacobian")
ax.grid(alpha=0.3, which="both")
ax.legend()
plt.show()
print(f"best step {steps[np.argmin(errs)]:.1e} with error {errs.min():.1e}")
assert 1e-7 < steps[np.argmin(errs)] < 1e-3 and errs.min() < 1e-9, 'the best step is near ε^(1/3)'"""),
("md", """## Checking the gradient of your own cost
Write the cost for one configuration with the model's kernels, then compare `jax.grad` with
central differences, or let `jax.test_util.check_grads` do it (it raises on a mismatch)."""),
("code", """target = jnp.array([0.6, 0.5, 1.0])

def my_cost(q):
    e = tip_pose_unchecked(seg, q) - target
    return jnp.sum(e**2) + 1e-3 * sc.potential_energy(seg, q)

q = jnp.array([0.9, 0.2, -0.1, 1.05])
g = jax.grad(my_cost)(q)
h = 1e-6
g_fd = np.array([(my_cost(q.at[k].add(h)) - my_cost(q.at[k].add(-h))) / (2 * h) for k in range(4)])
print("autodiff:", np.asarray(g))
print("central FD:", g_fd)
print(f"max difference: {np.max(np.abs(np.asarray(g) - g_fd)):.1e}")
assert np.max(np.abs(np.asarray(g) - g_fd)) < 1e-8
check_grads(my_cost, (q,), order=2, modes=["fwd", "rev"])
print("check_grads passed (orders 1-2, forward and reverse)")"""),
]

planning = [
("md", """# 03 · Planning behind an obstacle

The built-in example (`smoothcurve/examples/behind_obstacle.toml`) puts the target pose behind a
circular obstacle. Without contact the equilibria of the default model are circular arcs, and no
arc the actuators can make reaches it; leaning the middle of the arm on the obstacle does
(report Fig. 4). This notebook plans both ways, looks at the spread of the random starts,
estimates how many starts a planted scenario needs, and checks what the planned forces do on
their own in the forward statics. Lengths in m, forces in N, angles in rad."""),
("code", """import math
import time

import jax
import matplotlib.pyplot as plt
import numpy as np

import smoothcurve as sc
from smoothcurve.io.config import example_path
from smoothcurve.testing.scenarios import planted_suite
from smoothcurve.plotting import plot_comparison, plot_plan, plot_starts

# the compiled planners are kept on disk: a second run of this notebook does not compile again
print("compilation cache:", sc.enable_compilation_cache())
# one start count for the whole notebook: each new n_starts (or contact on/off) compiles again
N_STARTS = 16"""),
("md", """## Contact off and contact on (report Fig. 4)
`plan(..., contact=False)` fixes every contact force at zero; the obstacle stays solid. The
printed summaries give each plan's status, forces, tip error and contact (arc fraction σ and
signed normal force); the first call of each kind compiles the planner. This section plans the
report's example (`behind_obstacle`, its target planted in the report's whole-module model) with
`model="global"`; the exact-rod section below plans the default example with the default,
contact-adapted model."""),
("code", """problem, settings = sc.load_problem(example_path("behind_obstacle"))
key = jax.random.key(settings["seed"])
print("target pose [m, m, rad]:", np.asarray(problem.target))
print("what counts as solved:", sc.Tolerances())
print("obstacle: centre", np.asarray(problem.obstacles.centers[0]), "m, radius",
      float(problem.obstacles.radii[0]), "m")
t0 = time.perf_counter()
free = sc.plan(problem, key, N_STARTS, contact=False, model="global")
result = sc.plan(problem, key, N_STARTS, model="global")
print(f"both plans in {time.perf_counter() - t0:.1f} s (compiles and forward-statics checks included)")
for name, r in [("contact off", free), ("contact on", result)]:
    print(f"\\n--- {name}\\n{r.summary()}")
b = free.best
print(f"\\ncontact off, best start: smallest gap along the backbone {free.starts['min_gap'][b]:.2e} m, "
      f"solver: {sc.status_message(free.starts['solver_result'][b])}")
for k in result.contacts:
    print(f"contact on: contact at sigma = {k.sigma:.4f} with force {k.force:.4f} N "
          f"({abs(k.force) / problem.contact_force_max:.0%} of the bound)")
# the headline: contact on reaches the target (and the statics holds it), contact off cannot
assert result.status == sc.PlanStatus.SOLVED and result.verification.holds and result.contacts
assert result.position_error < 1e-3 * problem.segment.L0
assert free.status != sc.PlanStatus.SOLVED and free.position_error > 0.05
plot_comparison(free, result)
plt.show()"""),
("md", """Without contact the best the planner finds is an arc that misses the target by the tip error
printed above. If its status is `penetration` rather than `not_reached`, no start ended feasible:
the plan then reports the start with the smallest error, and its smallest dense gap (printed
above) says how far it pushes into the obstacle. Either way the target is out of reach of every
contact-free shape. With contact, the arm presses on the obstacle near its base and the
tip reaches the target within the tolerances printed at the top of the cell (`position` is
relative to L0, `heading` in rad)."""),
("md", """## The spread of the starts
Every start's final backbone, solved in green; the starts that fail are drawn in the colour of
their status. The table counts the statuses."""),
("code", """STATUS_COLOURS = {
    sc.PlanStatus.NOT_REACHED: "tab:gray",
    sc.PlanStatus.PENETRATION: "tab:orange",
    sc.PlanStatus.NOT_IN_EQUILIBRIUM: "tab:purple",
    sc.PlanStatus.CONTACT_INVALID: "tab:brown",
    sc.PlanStatus.NONFINITE: "black",
}

def plot_starts_by_status(r, ax, title):
    \"\"\"plot_starts, with the starts that are not solved recoloured by their status.\"\"\"
    plot_starts(r, ax)
    seg, status = r.problem.segment, r.starts["status"]
    for s, colour in STATUS_COLOURS.items():
        idx = np.flatnonzero(status == s)
        for i in idx:
            pts = np.asarray(sc.backbone(seg, r.starts["q"][i], 101))
            ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=0.8, alpha=0.6)
        if idx.size:
            ax.plot([], [], color=colour, label=f"{s.name.lower()} ({idx.size})")
    handles, labels = ax.get_legend_handles_labels()
    keep = [i for i, lab in enumerate(labels) if not lab.startswith("not solved")]
    ax.legend([handles[i] for i in keep], [labels[i] for i in keep], loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)

fig, axes = plt.subplots(1, 2, figsize=(10, 5))
plot_starts_by_status(free, axes[0], f"contact off: {N_STARTS} starts")
plot_starts_by_status(result, axes[1], f"contact on: {N_STARTS} starts")
fig.tight_layout()
plt.show()
print(f"{'status':20s} {'contact off':>12s} {'contact on':>11s}")
for s in sc.PlanStatus:
    print(f"{s.name.lower():20s} {np.sum(free.starts['status'] == s):12d} "
          f"{np.sum(result.starts['status'] == s):11d}")"""),
("md", """## Success rate against the number of starts
How many random starts does a scenario need? One run with many starts answers it without
solving again. Of the N starts of a scenario, s are solved. A run with k starts drawn from the
same distribution succeeds when at least one of its k starts is solved; treating the k starts as
k of the N drawn without replacement, none is solved with the hypergeometric probability
C(N − s, k) / C(N, k), so

p(k) = 1 − C(N − s, k) / C(N, k),

with p(1) = s/N and p(N) = 1 whenever s > 0. (For k ≪ N this is close to 1 − (1 − s/N)^k, the
rate for independent starts.) The scenarios are planted (`planted_suite(12, seed=0)`): each has a
hidden contact solution and no contact-free arc near its target. All use the compiled program of
the contact plan above, since they have the same shape and start count."""),
("code", """suite = planted_suite(12, seed=0)
t0 = time.perf_counter()
runs = [sc.plan(s.problem, jax.random.key(i), N_STARTS, verify=False, model="global")
        for i, s in enumerate(suite)]
elapsed = time.perf_counter() - t0
print(f"{len(runs)} scenarios x {N_STARTS} starts in {elapsed:.1f} s ({elapsed / len(runs):.2f} s a "
      f"scenario; compile {sum(r.compile_s for r in runs):.2f} s: the program is reused)")

def p_success(N, s, k):
    \"\"\"P(at least one of k starts drawn from N, s of them solved, is solved).\"\"\"
    return 1.0 - math.comb(N - s, k) / math.comb(N, k)

ks = np.arange(1, N_STARTS + 1)
p = np.array([[p_success(N_STARTS, r.n_solved, k) for k in ks] for r in runs])
for i, r in enumerate(runs):
    print(f"scenario {i}: {r.status.name.lower():12s} {r.n_solved:3d}/{N_STARTS} starts solved, "
          f"p(1) = {p[i, 0]:.3f}, p(2) = {p[i, 1]:.3f}, p(4) = {p[i, 3]:.3f}, p(8) = {p[i, 7]:.3f}")
# the closed form's own identities, and the headline: nearly every planted scenario is solved
assert np.allclose(p[:, 0], [r.n_solved / N_STARTS for r in runs])
assert all(p[i, -1] == 1.0 for i, r in enumerate(runs) if r.n_solved > 0)
assert sum(r.status == sc.PlanStatus.SOLVED for r in runs) >= 10
mean = p.mean(axis=0)
for target in (0.5, 0.9, 0.99):
    k = ks[np.argmax(mean >= target)] if np.any(mean >= target) else None
    print(f"mean success rate reaches {target:.0%} at k = {k}")

fig, ax = plt.subplots(figsize=(6.5, 4))
for i, r in enumerate(runs):
    ax.semilogx(ks, p[i], lw=1, alpha=0.7, label=f"scenario {i} (s = {r.n_solved})")
ax.semilogx(ks, mean, color="black", lw=2.5, label="mean over scenarios")
ax.set_xlabel("number of starts k [–]")
ax.set_ylabel("P(at least one solved start) [–]")
ax.set_title(f"estimated from one run of {N_STARTS} starts per scenario")
ax.set_ylim(-0.02, 1.02)
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=7, loc="lower right")
plt.show()"""),
("md", """A scenario with few solved starts needs many more starts than one with a large s: the printed
table lists s and p(k) per scenario (scenarios with equal s share one curve), and the start
counts at which the mean reaches 50 %, 90 % and 99 % are printed above the figure. A
scenario with s = 0 stays at p = 0 here, although a larger run might still solve it; and p(N) = 1
holds by construction, so the estimate is trustworthy only well below k = N."""),
("md", """## What the plan's forces do in the forward statics
A plan is a shape, actuator forces and a contact force that together satisfy the equilibrium.
`plan` checks the best plan (by default) with `sc.verify`: it applies only the planned actuator
forces, with the obstacle solid and nothing else, starting from the planned shape, and solves
the forward statics (`sc.solve_statics`). If the arm settles in the planned shape, the contact
force is not an extra input: it is the reaction the obstacle supplies. The dashed line below is
the forward statics' shape; the dotted one is what the same forces do with the obstacle removed
(then the equilibrium is an arc, given in closed form in the cell)."""),
("code", """v = result.verification
seg = problem.segment
print(f"statics status: {v.statics.status.name.lower()} ({v.statics.message})")
print(f"tip difference to the plan: {v.position_difference:.1e} m, heading {v.heading_difference:.1e} rad, "
      f"max |dq| {v.q_difference:.1e}")
print(f"stable: {v.stable} (smallest eigenvalue of the reduced Hessian {v.statics.min_eigenvalue:.3g} N m)"
      + (f": {v.reason}" if v.reason else ""))
for (s_, f_, k_), k in zip(v.statics.contacts, result.contacts):
    print(f"contact: statics sigma = {s_:.6f}, force = {f_:.6f} N; plan sigma = {k.sigma:.6f}, "
          f"force = {k.force:.6f} N")
# without the obstacle the same forces give the contact-free equilibrium, an arc:
# L = L0 + (N_a1 + N_a2) / k_axial, alpha_1 = d (N_a2 - N_a1) L / EI, higher modes 0
n1, n2 = result.forces
L = seg.L0 + (n1 + n2) / seg.k_axial
arc_q = np.array([seg.d * (n2 - n1) * L / seg.EI, 0.0, 0.0, L])
arc_tip = np.asarray(sc.tip_pose(seg, arc_q))
print(f"same forces, obstacle removed: tip {np.round(arc_tip, 4)} "
      f"({np.linalg.norm(arc_tip[:2] - result.tip_pose[:2]):.3f} m from the planned tip)")
assert v.holds and v.stable and v.position_difference < 1e-6 * seg.L0
assert np.linalg.norm(arc_tip[:2] - result.tip_pose[:2]) > 0.1, "the obstacle's reaction matters"

fig, ax = plt.subplots(figsize=(6, 6))
plot_plan(result, ax, title="plan and the forward statics of its forces")
for q, style, label in [(v.statics.q, "--", "forward statics, obstacle in place"),
                        (arc_q, ":", "same forces, obstacle removed (an arc)")]:
    pts = np.asarray(sc.backbone(seg, q, 201))
    ax.plot(pts[:, 0], pts[:, 1], style, color="tab:orange", lw=2, label=label)
ax.legend(loc="best", fontsize=8)
plt.show()"""),
("md", """The forward statics lands on the planned tip (the tip difference printed above) and finds the
contact where the plan put it, with the same force: the obstacle pushes back with exactly the
planned contact force, and the equilibrium is stable when the smallest eigenvalue is positive.
Remove the obstacle and the same actuator forces give a plain arc that passes through where the
obstacle was and ends away from the target (the distance is printed): the contact force is what
bends the arm behind it."""),
("md", """## On the exact elastic rod: the contact-adapted model
The plans above hold in the model, but on an exact elastic rod (an inextensible Kirchhoff rod
that finds its own contact, `smoothcurve.reference.exact_rod`) the example's forces land the tip
27 mm away: the exact curvature has a kink at the contact, which three whole-module Legendre
modes smooth over. `model="contact-adapted"` splits the module at its contact into two pieces,
each with its own modes, curvature continuous at the break. `on_the_rod.toml` asks for the exact
rod's tip under the example's forces. Below, each model's plan of it, its shape against the
exact rod under the plan's own forces, and their distance along the backbone."""),
("code", """from smoothcurve.reference import exact_rod

rod_problem, _ = sc.load_problem(example_path("on_the_rod"))
centre, radius = np.asarray(rod_problem.obstacles.centers[0]), float(rod_problem.obstacles.radii[0])
fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
for model, color in [("global", "tab:orange"), ("contact-adapted", "tab:blue")]:
    r = sc.plan(rod_problem, key, N_STARTS, model=model)
    pts = np.asarray(r.to_dict()["backbone"][0])
    n1, n2 = np.asarray(r.forces)
    L = float(np.asarray(r.q)[-1])
    rod = exact_rod(L, seg.EI, seg.d * (n2 - n1), obstacles=[(centre, radius)], n_samples=201)
    gap = np.linalg.norm(pts - rod.points, axis=1)
    print(f"{model}: {r.status.name.lower()}, forces ({n1:.4f}, {n2:.4f}) N, tip error in the "
          f"model {r.position_error:.2e} m; the exact rod's tip is "
          f"{np.linalg.norm(rod.tip_pose[:2] - np.asarray(rod_problem.target[:2])):.2e} m from "
          f"the target, the largest backbone distance {gap.max():.2e} m")
    axes[0].plot(pts[:, 0], pts[:, 1], color=color, lw=2, label=f"{model} plan")
    axes[0].plot(rod.points[:, 0], rod.points[:, 1], "k:", lw=1.5)
    axes[1].semilogy(np.linspace(0.0, 1.0, 201), np.maximum(gap, 1e-12), color=color, label=model)
axes[0].add_patch(plt.Circle(centre, radius, color="tab:red", alpha=0.3))
axes[0].plot(*np.asarray(rod_problem.target[:2]), "o", mfc="none", color="tab:red", ms=8)
axes[0].plot([], [], "k:", label="exact rod, same forces")
axes[0].set_aspect("equal", adjustable="datalim"); axes[0].legend(fontsize=8)
axes[0].set_title("the plans and the exact rod under their forces")
axes[1].set_xlabel("arc fraction σ"); axes[1].set_ylabel("|plan − exact rod| [m]")
axes[1].set_title("distance along the backbone (log scale)"); axes[1].legend(fontsize=8)
axes[1].grid(alpha=0.3)
fig.tight_layout(); plt.show()"""),
("md", """The global model cannot reach the rod's target (it stops millimetres short), and the exact
rod under its forces departs from its shape by centimetres beyond the contact. The adapted plan
finds the planted forces back, and the exact rod under them follows its backbone to about
1e-7 m. `benchmarks/fidelity.py` measures the same on 20 planted scenarios
(`benchmarks/results/fidelity.md`).""")
]

batch = [
("md", """# 04 · Many problems at once: a map of reachable targets

`sc.plan_batch(problems, key, n_starts)` plans a list of problems in one compiled call: a `vmap`
over problems around the `vmap` over starts. The problems must share `PlanningProblem.key`
(modes, contact points, check points, number of obstacles); targets, obstacles, bounds and
weights may differ. Problem i gets the starts that `plan(problems[i], jax.random.fold_in(key, i),
n_starts)` would use. Here the problems are a grid of targets around the obstacle of the
built-in example, planned with contact and without, to map where leaning on the obstacle helps.
The grid is planned in the report's global model (`model="global"`), whose batch is one
compiled call; the contact-adapted model (the default) refines each problem after it, one by one.
Lengths in m, forces in N, angles in rad."""),
("code", """import time

import jax
import matplotlib.pyplot as plt
import numpy as np

import smoothcurve as sc
from smoothcurve.io.config import example_path
from smoothcurve.testing.scenarios import arc_pose_distance
from smoothcurve.plotting import plot_plan

print("compilation cache:", sc.enable_compilation_cache())  # a second run does not compile again
example, _ = sc.load_problem(example_path("behind_obstacle"))
seg, obstacles = example.segment, example.obstacles
centre, radius = np.asarray(obstacles.centers[0]), float(obstacles.radii[0])
L_max = seg.L0 + 2 * example.force_max / seg.k_axial
print(f"obstacle: centre {centre} m, radius {radius} m; longest length L_max = {L_max:.3f} m")"""),
("md", """## Why the targets are tip positions, not poses
Count the unknowns of an equilibrium: n = 3 modes, two actuator forces, and per contact a force
and an arc fraction, 7 in all; the conditions are the 3 equilibrium rows plus, per contact,
touching (gap = 0) and tangency, 5 in all. A two-parameter family of equilibria is left, with
contact or without (the contact-free ones are the arcs set by (N_a1, N_a2)). Their tip poses
form a surface in (x, y, heading): at a fixed heading the reachable targets are a curve, and a
grid of (x, y) targets at one heading would hit it nowhere. So the heading is left free: its
weight in the cost is 0 and its tolerance is wider than π, and a target is a tip position. Its
third entry only seeds the starts' α₁ (the tip heading): it is set to the heading of the arc
through the target, 2 atan2(y, x).

The grid covers the obstacle's side of the workspace. Targets inside the obstacle are dropped
here; `PlanningProblem` itself rejects, with a `ValueError`, targets farther from the base than
L_max = L0 + 2 force_max / k_axial, so the loop catches that."""),
("code", """xs, ys = np.linspace(0.0, 1.2, 13), np.linspace(0.0, 1.0, 11)  # 0.1 m apart
grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
inside = np.hypot(*(grid - centre).T) <= radius
weights = sc.Weights(Q=(1e2, 1e2, 0.0))  # position errors only
tolerances = sc.Tolerances(heading=4.0)  # > pi: the wrapped heading error never fails
problems, targets, too_far = [], [], []
for x, y in grid[~inside]:
    try:
        problems.append(sc.PlanningProblem(seg, [x, y, 2 * np.arctan2(y, x)], obstacles,
                                           weights=weights))
        targets.append((x, y))
    except ValueError as err:  # farther than L_max
        too_far.append((x, y))
        message = str(err)
targets, too_far = np.array(targets), np.array(too_far)
print(f"{len(grid)} grid points: {inside.sum()} inside the obstacle, {len(too_far)} out of reach, "
      f"{len(problems)} problems")
print("ValueError for one out of reach:", message)"""),
("md", """## One batch with contact, one without
Each call compiles once for its shape (number of problems, starts, contact on or off) and then
solves every problem × start together; the cell prints both times."""),
("code", """N_STARTS = 8
key = jax.random.key(0)
runs = {}
for contact in (True, False):
    t0 = time.perf_counter()
    runs[contact] = sc.plan_batch(
        problems, key, N_STARTS, contact=contact, tolerances=tolerances, model="global"
    )
    r = runs[contact][0]
    print(f"contact {'on ' if contact else 'off'}: {len(problems)} problems x {N_STARTS} starts, "
          f"compile {r.compile_s:.1f} s, solve {r.solve_s:.2f} s = {1e3 * r.solve_s / len(problems):.0f} ms "
          f"a problem, {1e3 * r.solve_s / (len(problems) * N_STARTS):.1f} ms a start "
          f"(call {time.perf_counter() - t0:.1f} s)")
solved = {c: np.array([r.status == sc.PlanStatus.SOLVED for r in rs]) for c, rs in runs.items()}
both, contact_only = solved[True] & solved[False], solved[True] & ~solved[False]
free_only, neither = ~solved[True] & solved[False], ~solved[True] & ~solved[False]
print(f"reached with contact: {solved[True].sum()}, without: {solved[False].sum()}; "
      f"both {both.sum()}, only with contact {contact_only.sum()}, only without {free_only.sum()}, "
      f"neither {neither.sum()}")
starts_solved = np.array([r.n_solved for r in runs[True]])[solved[True]]
print(f"starts solved per reached target (contact on): min {starts_solved.min()}, "
      f"median {np.median(starts_solved):.0f} of {N_STARTS}")
# contact reaches every target that the arcs reach, and more; every solved plan is verified
assert solved[True].sum() > solved[False].sum() and free_only.sum() == 0
assert all(r.verification.holds for rs in runs.values() for r in rs if r.status == sc.PlanStatus.SOLVED)"""),
("md", """## Cross-check against the contact-free arcs
Without contact the equilibria are arcs: the arc through the origin (pointing along +x) and a
target (x, y) has tip heading t = 2 atan2(y, x) and length L = |(x, y)| · (t/2) / sin(t/2). The
target is reachable without contact when such an arc exists within the force bounds, which
`arc_pose_distance` (distance from a pose to the nearest arc on a lattice of forces) tests with
the pose (x, y, t), and when that arc clears the obstacle. The printed table compares this
prediction with the contact-free plans; the black line in the map bounds the arc tips over all
forces in [0, force_max]², and the grey region inside it holds all arc tips."""),
("code", """THRESHOLD = 5e-3  # pose distance; above the lattice spacing of arc_pose_distance(grid=601)
t_arc = 2 * np.arctan2(targets[:, 1], targets[:, 0])
dist = np.array([arc_pose_distance(seg, example.force_max, [x, y, t], grid=601)
                 for (x, y), t in zip(targets, t_arc)])
L_arc = np.hypot(*targets.T) / np.sinc(t_arc / (2 * np.pi))
near = dist <= THRESHOLD
clears = np.zeros(len(targets), bool)
for i in np.flatnonzero(near):
    pts = np.asarray(sc.backbone(seg, [t_arc[i], 0.0, 0.0, L_arc[i]], 201))
    clears[i] = np.min(np.hypot(*(pts - centre).T)) > radius
predicted = near & clears
print(f"arc within {THRESHOLD} of the target: {near.sum()}, of which the arc clears the obstacle: "
      f"{predicted.sum()}")
print(f"{'':28s} {'planner: reached':>17s} {'not reached':>12s}")
for name, m in [("arcs: reachable", predicted), ("arcs: not reachable", ~predicted)]:
    print(f"{name:28s} {np.sum(m & solved[False]):17d} {np.sum(m & ~solved[False]):12d}")
assert np.sum(predicted != solved[False]) <= 2, "the contact-free planner agrees with the arcs"

def arc_tips(n1, n2):
    \"\"\"Tip positions [m] of the contact-free arcs of actuator forces n1, n2 [N].\"\"\"
    L = seg.L0 + (n1 + n2) / seg.k_axial
    t = seg.d * (n2 - n1) * L / seg.EI
    return L * np.sinc(t / np.pi), L * np.sin(t / 2) * np.sinc(t / (2 * np.pi))

side = np.linspace(0.0, example.force_max, 200)  # walk the boundary of the force square
n1 = np.concatenate([side, np.full(200, example.force_max), side[::-1], np.zeros(200)])
n2 = np.concatenate([np.zeros(200), side, np.full(200, example.force_max), side[::-1]])
boundary = np.stack(arc_tips(n1, n2), axis=1)"""),
("code", """fig, axes = plt.subplots(1, 2, figsize=(13, 6))
ax = axes[0]
ax.add_patch(plt.Circle(centre, radius, color="tab:red", alpha=0.35, lw=0))
ax.fill(*boundary.T, color="0.85", alpha=0.6, lw=0)
ax.plot(*boundary.T, color="black", lw=1, label="tips of all contact-free arcs (forces in bounds)")
ring = np.linspace(0, np.pi / 2, 100)
ax.plot(L_max * np.cos(ring), L_max * np.sin(ring), "--", color="0.5", lw=1, label="L_max from the base")
for mask, style, label in [
    (both, dict(color="tab:green", ms=8), "reached with and without contact"),
    (contact_only, dict(color="tab:blue", ms=8), "reached only with contact"),
    (free_only, dict(color="tab:orange", ms=8), "reached only without contact"),
    (neither, dict(color="0.7", ms=4), "not reached"),
]:
    ax.plot(*targets[mask].T, "o", ls="none", label=f"{label} ({mask.sum()})", **style)
ax.plot(*targets[predicted].T, "s", ms=12, mfc="none", mec="black", ls="none",
        label=f"arcs predict reachable without contact ({predicted.sum()})")
ax.plot(*targets[near & ~clears].T, "s", ms=12, mfc="none", mec="tab:red", ls="none",
        label=f"an arc reaches it, through the obstacle ({np.sum(near & ~clears)})")
ax.plot(*grid[inside].T, "x", color="tab:red", ls="none", label=f"excluded: in the obstacle ({inside.sum()})")
if len(too_far):
    ax.plot(*too_far.T, "x", color="0.4", ls="none", label=f"excluded: beyond L_max ({len(too_far)})")
ax.set_xlim(xs[0] - 0.08, xs[-1] + 0.08)
ax.set_ylim(ys[0] - 0.08, ys[-1] + 0.08)
ax.set_aspect("equal")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.set_title(f"tip positions reached ({N_STARTS} starts, heading free)", fontsize=10)
ax.grid(alpha=0.3)
ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)

idx = np.flatnonzero(contact_only)
rs = [runs[True][i] for i in idx]
pick = rs[np.argmin([r.tip_pose[0] for r in rs])]  # the one farthest behind the obstacle
plot_plan(pick, axes[1], title="plans of the targets reached only with contact\\n"
          "(the red arrow is the seed heading, not enforced)")
for r in rs:
    if r is not pick:
        pts = np.asarray(sc.backbone(seg, r.q, 101))
        axes[1].plot(pts[:, 0], pts[:, 1], color="tab:blue", lw=0.8, alpha=0.6)
axes[1].plot([], [], color="tab:blue", lw=0.8, label="other contact-only plans")
axes[1].legend(fontsize=8, loc="lower right")
fig.tight_layout()
plt.show()"""),
("md", """Targets reached only with contact lie in the sector whose arcs would pass through the obstacle
(red squares), on or just inside the inner edge of the band of arc tips: pressed against the
obstacle near its base, the arm bends more than an arc and its tip ends closer to the base. The contact-free map
agrees with the arcs when the off-diagonal entries of the table above are zero; a grid point
near the edge of the black line may fall on either side. These maps are lower bounds: a target
counts as reached when one of its few starts is solved (the cell above prints how many starts
solved the reached targets)."""),
("md", """## How long it takes
The batch's `compile_s` and `solve_s` are those of the whole call, the same on every result.
Time per problem is the solve time over the number of problems (printed in the batch cell
above); the cell below sums it up."""),
("code", """for contact, rs in runs.items():
    r = rs[0]
    print(f"contact {'on ' if contact else 'off'}: compile {r.compile_s:.1f} s, solve {r.solve_s:.2f} s "
          f"for {len(rs)} problems -> {1e3 * r.solve_s / len(rs):.0f} ms a problem; "
          f"with the compile {(r.compile_s + r.solve_s) / len(rs):.2f} s a problem")"""),
]

diff = [
("md", """# 06 · Differentiable statics: gradients through equilibria

`sc.solve_statics` is differentiable with respect to the forces, the loads, the obstacles and
the module parameters (EI, k_axial, L0, d), under `jax.grad`, `jacfwd`, `jacrev`, `vmap` and
`jit`. The derivatives are implicit: the implicit function theorem on the equilibrium and
contact conditions at the solution, with its contacts held; the solver's iterations are never
differentiated. This notebook fits a module's stiffness and moment arm to noisy marker
positions with optax, places a peg so that a plan needs the least actuator effort (descending
through `sc.plan_jacobian`), and compares the tip compliance of a free arc with that of the same
forces leaning on a peg. Lengths in m, forces in N."""),
("code", """import time
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import optax
import smoothcurve as sc

sc.enable_compilation_cache()
seg = sc.Segment()  # EI = 1 N m^2, k_axial = 300 N/m, L0 = 1 m, d = 0.05 m
forces = jnp.array([0.164, 51.444])  # N: the built-in example's plan, leaning on its peg
peg = sc.Obstacles.from_list([((0.223671, 0.223591), 0.179477)])
leaning = sc.solve_statics(seg, forces, peg)
print(leaning.status.name, "- contact at sigma = %.4f with %.3f N" % leaning.contacts[0][:2])

def tip_x(F):
    return sc.solve_statics(seg, F, peg, q0=leaning.q).tip_pose[0]

print("d tip_x / d forces =", np.asarray(jax.grad(tip_x)(forces)), "m/N")"""),
("md", """## 1 · System identification: EI and d from marker positions

Ten markers along the backbone are observed with 0.5 mm noise, in two experiments: the
forces above, leaning on the peg, and the same with a known 1 N weight hung from the tip.
The weight matters: under actuation and contact alone the shape depends on d/EI only
(doubling both doubles the actuator couple and the contact force, and leaves the shape), so
only a known load separates the two."""),
("code", """true = {"EI": 1.0, "d": 0.05}
markers = jnp.linspace(0.1, 1.0, 10)  # arc fractions of the markers
experiments = [None, (jnp.array([1.0]), jnp.array([[0.0, -1.0]]))]  # no load; 1 N at the tip
noise = 5e-4  # m

def observe(EI, d, q0s):
    seg_ = sc.Segment(EI=EI, d=d)
    pts, qs = [], []
    for loads, q0 in zip(experiments, q0s):
        sol = sc.solve_statics(seg_, forces, peg, loads=loads, q0=q0)
        pts.append(jax.vmap(lambda s: sc.point(seg_, sol.q, s))(markers))
        qs.append(sol.q)
    return jnp.concatenate(pts), qs

clean, _ = observe(true["EI"], true["d"], (leaning.q, leaning.q))
observed = np.asarray(clean) + noise * np.random.default_rng(0).standard_normal(clean.shape)
print(observed.shape[0], "observed marker positions")"""),
("md", """**Gradient descent with optax.** Adam on log EI and log d (positive by construction), from
a start 60 % too stiff and 30 % short of the moment arm. Each step re-solves both equilibria
(warm, from the last step's shapes) and differentiates them implicitly."""),
("code", """def loss(p, q0s):
    pts, qs = observe(jnp.exp(p[0]), jnp.exp(p[1]), q0s)
    return jnp.mean(jnp.sum((pts - observed) ** 2, axis=1)), qs

start = jnp.log(jnp.array([1.6, 0.035]))
p, q0s = start, [leaning.q, leaning.q]
opt = optax.adam(0.03)
state = opt.init(p)
value_and_grad = jax.value_and_grad(loss, has_aux=True)
history = []
t0 = time.perf_counter()
for step in range(120):
    (value, q0s), g = value_and_grad(p, q0s)
    updates, state = opt.update(g, state)
    p = optax.apply_updates(p, updates)
    history.append((float(value), *np.exp(np.asarray(p))))
adam_s = time.perf_counter() - t0
EI_adam, d_adam = np.exp(np.asarray(p))
print(f"optax adam: EI = {EI_adam:.4f} N m^2, d = {d_adam:.5f} m (true 1 and 0.05), d/EI = "
      f"{d_adam / EI_adam:.5f} m/(N m^2); rms misfit {np.sqrt(history[-1][0]) * 1e3:.3f} mm; "
      f"{adam_s:.1f} s for {len(history)} steps")"""),
("md", """Adam finds the ratio d/EI within a few dozen steps, then crawls along the narrow valley in
which the two move together: the tip weight fixes their scale only weakly. The exact
Jacobian of the marker residuals (`jax.jacfwd` through both solves) gives a Gauss–Newton
method instead; with Levenberg–Marquardt damping it converges in a handful of iterations."""),
("code", """def residuals_and_shapes(p, q0s):
    pts, qs = observe(jnp.exp(p[0]), jnp.exp(p[1]), q0s)
    return (pts - observed).ravel(), qs

t0 = time.perf_counter()
p, q0s = start, [leaning.q, leaning.q]
r, q0s = residuals_and_shapes(p, q0s)
cost, damping, iterations = float(r @ r), 1e-3, 0
while iterations < 30:
    iterations += 1
    J = jax.jacfwd(lambda p_: residuals_and_shapes(p_, q0s)[0])(p)  # (40, 2), exact
    A, b = J.T @ J, J.T @ r
    step = -jnp.linalg.solve(A + damping * jnp.diag(jnp.diag(A)), b)
    r_new, q_new = residuals_and_shapes(p + step, q0s)
    if float(r_new @ r_new) < cost:
        p, r, q0s, cost, damping = p + step, r_new, q_new, float(r_new @ r_new), damping / 3
    else:
        damping *= 4
    if float(jnp.max(jnp.abs(step))) < 1e-8:
        break
lm_s = time.perf_counter() - t0
EI_lm, d_lm = np.exp(np.asarray(p))
print(f"Levenberg-Marquardt, exact Jacobian: EI = {EI_lm:.4f} N m^2, d = {d_lm:.5f} m; rms misfit "
      f"{np.sqrt(cost / len(markers) / 2) * 1e3:.3f} mm; {iterations} iterations, {lm_s:.1f} s "
      "(its first Jacobian compiles)")"""),
("md", """The same fit with SciPy's `least_squares` on the marker residuals, its Jacobian by finite
differences of re-solved statics (what one does without derivatives)."""),
("code", """from scipy.optimize import least_squares

def residuals(lp):
    pts, _ = observe(np.exp(lp[0]), np.exp(lp[1]), (leaning.q, leaning.q))
    return (np.asarray(pts) - observed).ravel()

t0 = time.perf_counter()
fit = least_squares(residuals, np.asarray(start), diff_step=1e-6)
scipy_s = time.perf_counter() - t0
EI_ls, d_ls = np.exp(fit.x)
rms = np.sqrt(np.mean(np.sum(fit.fun.reshape(-1, 2) ** 2, axis=1)))
print(f"scipy least_squares: EI = {EI_ls:.4f} N m^2, d = {d_ls:.5f} m; rms misfit {rms * 1e3:.3f} mm; "
      f"{fit.nfev} residual and {fit.njev} Jacobian evaluations, {scipy_s:.1f} s")

h = np.asarray(history)
fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
axes[0].semilogy(np.sqrt(h[:, 0]) * 1e3, label="Adam")
axes[0].axhline(np.sqrt(cost / len(markers) / 2) * 1e3, color="k", ls=":", label="least-squares optimum")
axes[0].set_xlabel("Adam step"); axes[0].set_ylabel("rms misfit [mm]"); axes[0].legend()
axes[1].plot(h[:, 1], h[:, 2], ".-", ms=3, label="Adam path")
axes[1].plot([true["EI"]], [true["d"]], "k*", ms=12, label="true")
axes[1].plot([EI_lm], [d_lm], "g^", mfc="none", ms=10, label="Levenberg-Marquardt (exact J)")
axes[1].plot([EI_ls], [d_ls], "rs", mfc="none", label="SciPy least squares (FD J)")
axes[1].set_xlabel("EI [N m²]"); axes[1].set_ylabel("d [m]"); axes[1].legend(fontsize=8)
fig.tight_layout()
plt.show()"""),
("md", """Levenberg–Marquardt with the exact Jacobian and SciPy with finite differences land on the
same least-squares optimum, within the noise of the truth; Adam gets the ratio but not yet the
scale. Derivatives through the equilibrium make the second-order method cheap: each
iteration is two solves and one forward-mode Jacobian, with no step size to tune."""),
("md", """## 2 · Design: where to put a peg so that the arm needs the least effort

A target at (0.611, 0.770) m, position only (the heading has no weight), can be reached by a
free arc with N = (3.57, 35.43) N, an effort |N|² of 1268 N². A peg of radius 0.15 m that the
arm leans on can lower that a great deal. The peg is mounted on a plate, so its centre must stay
in the box [0.55, 0.75] × [0.35, 0.55] m. For a peg in contact the plan is isolated, so the
effort is a function of the peg's centre c, and `sc.plan_jacobian(result, "obstacles")` gives
its gradient, d|N|²/dc = 2 Nᵀ dN/dc. Projected Adam descends on c. Each step re-plans from
scratch (32 starts, one compiled program), so a change of the active set (the contact released,
or another branch) is found by the planner, not assumed by the linearisation; the step before
also predicts the new forces to first order, which checks the derivative as the descent goes."""),
("code", """target = jnp.array([0.6113599, 0.7704102, 0.0])
position_only = sc.Weights(Q=(1e2, 1e2, 0.0))
any_heading = sc.Tolerances(heading=4.0)  # rad: no heading requirement
lower, upper = jnp.array([0.55, 0.35]), jnp.array([0.75, 0.55])

def peg_problem(c):
    return sc.PlanningProblem(seg, target, sc.Obstacles.from_list([(tuple(map(float, c)), 0.15)]),
                              weights=position_only)

free_plan = sc.plan(peg_problem((5.0, 5.0)), 0, 32, contact=False, tolerances=any_heading,
                    exact=False)
free_effort = float(np.sum(free_plan.forces ** 2))
print("free arc:", free_plan.status.name, "N =", free_plan.forces.round(3), f"effort {free_effort:.0f} N^2")

c = jnp.array([0.70, 0.40])
opt = optax.adam(1e-2, b1=0.5)
state = opt.init(c)
path, prediction_errors, previous = [], [], None
t0 = time.perf_counter()
for step in range(30):
    r = sc.plan(peg_problem(c), 0, 32, tolerances=any_heading, exact=False)
    if r.status != sc.PlanStatus.SOLVED:
        print(f"step {step}: {r.status.name} at c = {np.asarray(c)}; keeping the last design")
        break
    held = [(k.obstacle, k.module) for k in r.contacts]
    if previous is not None and held != previous["held"]:
        print(f"step {step}: the active set changed from {previous['held']} to {held}")
    J = sc.plan_jacobian(r, "obstacles")["forces"][:, :2]  # dN/dc (2, 2)
    if previous is not None and held == previous["held"]:
        predicted = previous["N"] + previous["J"] @ (np.asarray(c) - previous["c"])
        prediction_errors.append(float(np.max(np.abs(predicted - r.forces))))
    effort = float(np.sum(r.forces ** 2))
    path.append((*np.asarray(c), effort, r))
    previous = {"N": r.forces, "J": J, "c": np.asarray(c), "held": held}
    grad = jnp.asarray(2.0 * r.forces @ J)
    updates, state = opt.update(grad, state)
    c_new = optax.projections.projection_box(optax.apply_updates(c, updates), lower, upper)
    if float(jnp.max(jnp.abs(c_new - c))) < 1e-5:
        break
    c = c_new
design_s = time.perf_counter() - t0
x_best, y_best, effort_best, best_plan = min(path, key=lambda p: p[2])
print(f"{len(path)} plans in {design_s:.1f} s (the first compiles the planner and plan_jacobian)")
print(f"start c = (0.700, 0.400) m: effort {path[0][2]:.1f} N^2; best c = ({x_best:.4f}, {y_best:.4f}) m: "
      f"effort {effort_best:.1f} N^2, N = {best_plan.forces.round(3)} N, contact {best_plan.contacts[0].force:.3f} N "
      f"at sigma = {best_plan.contacts[0].sigma:.3f}")
print(f"first-order prediction of the re-planned forces, worst error over the descent: "
      f"{max(prediction_errors):.2e} N")"""),
("code", """fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
ax = axes[0]
for (x, y, e, r), color, name in ((path[0], "C0", "start"), (min(path, key=lambda p: p[2]), "C3", "best")):
    pts = r.shape.backbone(201).reshape(-1, 2)  # the answering model's shape
    ax.plot(pts[:, 0], pts[:, 1], color=color, label=f"{name}: |N|² = {e:.0f} N²")
    ax.add_patch(plt.Circle((x, y), 0.15, color=color, alpha=0.25))
free_pts = np.asarray(sc.backbone(seg, free_plan.q, 201))
ax.plot(free_pts[:, 0], free_pts[:, 1], "k:", label=f"free arc: {free_effort:.0f} N²")
ax.add_patch(plt.Rectangle(lower, *(upper - lower), fill=False, ls="--", color="gray", label="mounting box"))
xy = np.array([(p[0], p[1]) for p in path])
ax.plot(xy[:, 0], xy[:, 1], ".-", color="gray", ms=3, label="peg centre path")
ax.plot(*np.asarray(target[:2]), "k*", ms=12)
ax.set_aspect("equal"); ax.grid(alpha=0.3); ax.legend(fontsize=8, loc="lower left")
ax.set_title("the arm leaning on its peg")
axes[1].semilogy([p[2] for p in path], ".-")
axes[1].axhline(free_effort, color="k", ls=":", label="free arc")
axes[1].set_xlabel("descent step"); axes[1].set_ylabel("actuator effort |N|² [N²]"); axes[1].legend()
fig.tight_layout()
plt.show()"""),
("md", """Leaning on a well-placed peg, the contact force does much of the bending that the
actuators would otherwise do, so the effort falls far below the free arc's. The descent moves
the peg down and towards the base along a valley in which the contact force grows; it has not
settled after 30 steps, and with more it would run into the mounting box, which then decides
the design. The first-order predictions of each re-planned force agree to a fraction of a
newton at steps of up to a centimetre (the error is second order in the step); they would not
across a change of active set, which is why each step re-plans."""),
("md", """## 3 · Compliance: a free arc against the same forces leaning on a peg

`sc.compliance` is d(tip pose)/d(tip wrench) at an equilibrium with its contacts held, for a
dead tip force (Fx, Fy) and a tip couple Mz, in the contact-adapted model (the default: the
module split at its contact, which the exact rod confirms to about 1e-5; `model="global"` gives
the report's whole-module model). Leaning on the peg, the backbone is held at the contact: the
tip is stiffer, most of all across the arm."""),
("code", """free = sc.solve_statics(seg, forces)  # the same forces, the peg taken away
C_free = sc.compliance(seg, free.q, forces)
C_lean = sc.compliance(seg, leaning.q, forces, peg)
np.set_printoptions(precision=4, suppress=True)
print("compliance [m/N, m/(N m); rad/N, rad/(N m)], free arc:\\n", C_free)
print("leaning on the peg:\\n", C_lean)
fig, ax = plt.subplots(figsize=(6, 6))
t = np.linspace(0, 2 * np.pi, 100)
for name, sol, C, color in (("free", free, C_free, "C0"), ("leaning", leaning, C_lean, "C1")):
    pts = np.asarray(sc.backbone(seg, sol.q, 201))
    ax.plot(pts[:, 0], pts[:, 1], color=color, label=f"{name}: principal compliances "
            f"{', '.join(f'{v:.3f}' for v in np.linalg.eigvalsh(C[:2, :2]))} m/N")
    w, V = np.linalg.eigh(C[:2, :2])
    ellipse = (V @ np.diag(np.sqrt(w)) @ np.stack([np.cos(t), np.sin(t)])).T * 0.3
    tip = np.asarray(sol.tip_pose[:2])
    ax.plot(tip[0] + ellipse[:, 0], tip[1] + ellipse[:, 1], color=color, ls="--")
c = np.asarray(peg.centers[0]); r = float(peg.radii[0])
ax.add_patch(plt.Circle(c, r, color="gray", alpha=0.4))
ax.set_aspect("equal"); ax.grid(alpha=0.3); ax.legend(fontsize=8, loc="lower right")
ax.set_title("tip compliance ellipses (sqrt of the principal compliances, scaled)")
plt.show()"""),
]

trajectories = [
("md", """# 05 · Quasi-static trajectories: a schedule the arm can follow

A shape plan says where the arm should end, not how to get there. `sc.plan_trajectory` plans
the whole path as a sequence of contact-implicit equilibria, steps k = 0…K from rest, with at
most `max_force_step` N per actuator a step, and proves it *executable* with the forward
statics: from step k − 1's shape with step k's forces, the statics must land on step k's shape
(within 1e-6 of the arm's length) and find it stable (model.md §10). Lengths in m, forces in N."""),
("code", """import numpy as np
import matplotlib.pyplot as plt

import smoothcurve as sc
from smoothcurve.io.files import example_path
from smoothcurve.trajectory.executability import naive_ramp
from smoothcurve.plotting import animation_frames, plot_schedule, plot_trajectory

sc.enable_compilation_cache()
seg = sc.Segment()  # EI = 1 N m^2, k_axial = 300 N/m, L0 = 1 m, d = 0.05 m
STEPS, STARTS, RATE = 12, 16, 6.0"""),
("md", """## The report's scene as a trajectory
The built-in example: the arm leans on a circle to reach a pose behind it. Here the plain ramp
of the plan's forces happens to work as well: the arm meets the circle on the side it needs."""),
("code", """problem, _ = sc.load_problem(example_path("behind_obstacle"))
report = sc.plan_trajectory(problem, 0, STARTS, STEPS, max_force_step=RATE)
print(report.summary())
ramp = naive_ramp(problem, report.plan, STEPS)
print("naive ramp executable:", ramp.executable, ramp.reason)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
plot_trajectory(report, axes[0]); plot_schedule(report, axes[1])
fig.tight_layout(); plt.show()"""),
("md", """## Behind an obstacle: the naive ramp fails
A small circle sits just above the line of the straight arm, beyond its rest tip. The target
is planted: the arm first extends under the circle, then bends up against it from below. The
ramp of the same final forces bends up too early and passes above the circle: it meets the
obstacle on the wrong side, and ends far from the planned shape. The planned schedule extends
first, then bends."""),
("code", """obstacles = sc.Obstacles.from_list([sc.Circle((1.25, 0.09), 0.08)])
problem = sc.PlanningProblem(seg, (1.30251847, 0.01955517, 0.2255305), obstacles)
result = sc.plan_trajectory(problem, 0, STARTS, STEPS, max_force_step=RATE)
print(result.summary())
ramp = naive_ramp(problem, result.plan, STEPS)
print("naive ramp executable:", ramp.executable, "-", ramp.reason)
# check the schedule step by step with our own statics calls
for k in range(1, STEPS + 1):
    sol = sc.solve_statics(seg, result.forces[k], obstacles, q0=result.q[k - 1])
    assert sol.stable and np.abs(np.asarray(sol.q) - result.q[k]).max() < 1e-6"""),
("code", """fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
plot_trajectory(result, axes[0], title="planned schedule (executable)")
s = np.linspace(0, 1, 101)
for k, q in enumerate(ramp.q):
    pts = np.asarray(sc.backbone(seg, q, 101))
    axes[1].plot(pts[:, 0], pts[:, 1], color=plt.cm.viridis(k / STEPS), lw=2 if k == STEPS else 1)
axes[1].add_patch(plt.Circle((1.25, 0.09), 0.08, color="tab:red", alpha=0.35))
axes[1].plot(*problem.target[:2], "o", color="tab:red", mfc="none")
axes[1].set_aspect("equal"); axes[1].grid(alpha=0.3); axes[1].set_title("naive ramp (followed by the statics)")
plot_schedule(result, axes[2])
fig.tight_layout(); plt.show()"""),
("md", """## The animation frames
`smoothcurve trajectory PROBLEM.toml --animate T.gif` writes these frames as a GIF
(`smoothcurve.plotting.animate_trajectory`, matplotlib's Pillow writer)."""),
("code", """frames = animation_frames(result)
fig, axes = plt.subplots(2, 7, figsize=(16, 5), sharex=True, sharey=True)
for k, ax in enumerate(axes.ravel()):
    if k > STEPS:
        ax.axis("off"); continue
    ax.add_patch(plt.Circle((1.25, 0.09), 0.08, color="tab:red", alpha=0.35))
    ax.plot(frames[k, :, 0], frames[k, :, 1], "k", lw=2)
    ax.set_title(f"step {k}: {result.forces[k][0]:.0f}, {result.forces[k][1]:.0f} N", fontsize=8)
    ax.set_aspect("equal")
fig.tight_layout(); plt.show()"""),
]

friction = [
("md", """# 07 · Friction: what leaning with friction adds to the reach

With a frictionless contact the arm's reachable tip poses form a 2-D set in the 3-D pose space:
two actuator forces, and a contact that must sit on the obstacle, tangent to it. A Coulomb
contact (|f_t| ≤ μ f_n) adds the tangential force, and with it the load path: a contact sticks
until its friction force reaches the cone's edge, then slips (docs/friction.md).

This notebook takes the built-in example's segment and post with μ = 0.5. It draws the
frictionless reach, loads and unloads the arm with friction, and measures how far the
equilibria that friction holds lie from everything the frictionless arm can reach. Lengths in
m, forces in N, angles in rad."""),
("code", """import matplotlib.pyplot as plt
import numpy as np

import smoothcurve as sc
from smoothcurve.statics.friction import solve_frictional

seg = sc.Segment(EI=1.0, k_axial=300.0, L0=1.0, d=0.05, n_modes=3)
CENTER, RADIUS, MU = (0.223671, 0.223591), 0.179477, 0.5
post = [sc.Circle(CENTER, RADIUS, friction=MU)]
frictionless = [sc.Circle(CENTER, RADIUS)]


def frictionless_tips(forces):
    # the frictionless equilibria along a path of forces, each step from the last (without
    # friction the answer does not depend on the path), in the contact-adapted model
    eq, tips = None, []
    for f in forces:
        eq = solve_frictional(seg, f, frictionless, previous=eq)
        tips.append(eq.tip_pose)
    return np.array(tips)"""),
("md", """## The frictionless reach
Every (N_a1, N_a2) on a grid, solved in the contact-adapted statics without friction: the tip
poses with the arm on the post. Each row of fixed N_a1 is a curve; together they sweep the 2-D
set."""),
("code", """N1s = np.linspace(0.0, 2.0, 6)
N2s = np.linspace(28.0, 56.0, 15)
reach = np.array([frictionless_tips([[n1, n2] for n2 in N2s]) for n1 in N1s])  # (N_a1, N_a2, pose)
fig, ax = plt.subplots(figsize=(5.5, 4.5))
for i, n1 in enumerate(N1s):
    ax.plot(reach[i, :, 0], reach[i, :, 1], color=plt.cm.cividis(i / (len(N1s) - 1)), lw=1)
ax.set_xlabel("tip x [m]"); ax.set_ylabel("tip y [m]")
ax.set_title("frictionless reach: one curve per N_a1 (0 to 2 N)")
ax.set_aspect("equal", adjustable="datalim"); ax.grid(alpha=0.3); plt.show()"""),
("md", """## A load cycle with friction
N_a1 = 0.164 N; N_a2 ramps from rest to 54 N, then back down to 30 N and up again, one load
step at a time, each from the last (`sc.solve_statics(..., previous=...)`). The plot shows each
state's heading less the frictionless heading at the same forces: loading and unloading follow
different curves. Just after each reversal the contact sticks (finer steps there): the friction
force turns from one edge of the cone to the other while the contact stays put."""),
("code", """N1 = 0.164
cycle = np.concatenate([np.linspace(28.0, 54.0, 14), 54.0 - 0.02 * np.arange(1, 11), np.linspace(52.0, 30.0, 12),
                        30.0 + 0.02 * np.arange(1, 11), np.linspace(32.0, 54.0, 12)])
eq = sc.solve_statics(seg, [N1, cycle[0]], post)
states = []
for n2 in cycle:
    eq = sc.solve_statics(seg, [N1, n2], post, previous=eq)
    c = eq.active[0]
    states.append((n2, eq.tip_pose, c.state, c.friction_used))
free_cycle = frictionless_tips([[N1, n2] for n2 in cycle])
dtheta = np.array([p[2] for _, p, _, _ in states]) - free_cycle[:, 2]
stick = np.array([s == "stick" for _, _, s, _ in states])
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(cycle, 1e3 * dtheta, "-", color="0.6", lw=1)
ax.plot(cycle[~stick], 1e3 * dtheta[~stick], "r.", label="slip")
ax.plot(cycle[stick], 1e3 * dtheta[stick], "g.", label="stick")
ax.set_xlabel("N_a2 [N]"); ax.set_ylabel("heading − frictionless heading [mrad]")
ax.set_title(f"a load cycle with μ = {MU}"); ax.legend(); ax.grid(alpha=0.3); plt.show()"""),
("md", """## How far friction takes the tip beyond the frictionless reach
Sticking states, from each of several loaded states unloaded in small steps until the contact
slips back. For each, the frictionless poses with the same tip heading form a curve (one point
per N_a1 row of the grid, interpolated in N_a2); the distance to that curve is the part of the
pose that no frictionless equilibrium of the grid reaches."""),
("code", """def distance_to_reach(pose):
    pts = []
    for i in range(len(N1s)):
        h = reach[i, :, 2]
        if h.min() <= pose[2] <= h.max():
            o = np.argsort(h)
            pts.append([np.interp(pose[2], h[o], reach[i, o, 0]), np.interp(pose[2], h[o], reach[i, o, 1])])
    pts = np.array(pts)
    if len(pts) < 2:
        return np.nan
    a, b = pts[:-1], pts[1:]
    t = np.clip(np.sum((pose[:2] - a) * (b - a), 1) / np.sum((b - a) ** 2, 1), 0, 1)
    return np.min(np.hypot(*(a + t[:, None] * (b - a) - pose[:2]).T))

rows = []
for n2 in np.linspace(40.0, 54.0, 3):
    eq = sc.solve_statics(seg, [N1, n2], post)
    for k in range(1, 60):
        eq = sc.solve_statics(seg, [N1, n2 - 0.02 * k], post, previous=eq)
        c = eq.active[0]
        if c.state != "stick":
            break
        rows.append((n2, c.friction_used, distance_to_reach(eq.tip_pose)))
rows = np.array(rows)
ok = np.isfinite(rows[:, 2])
fig, ax = plt.subplots(figsize=(5.5, 3.8))
pts = ax.scatter(rows[ok, 1], 1e3 * rows[ok, 2], c=rows[ok, 0], cmap="viridis", s=12)
fig.colorbar(pts, ax=ax, label="loaded to N_a2 [N]")
ax.set_xlabel("|f_t| / (μ f_n)"); ax.set_ylabel("distance from the frictionless reach [mm]")
ax.set_title("sticking states outside the frictionless reach")
ax.grid(alpha=0.3); plt.tight_layout(); plt.show()
print(f"{ok.sum()} sticking states; largest distance {1e3 * np.nanmax(rows[:, 2]):.3f} mm")"""),
("md", """The frictionless reach is a surface in the pose space; with friction the sticking states
leave it, further the more of the cone they use. A planner with friction (`sc.plan` on obstacles
with `friction`) answers with a schedule from rest (a ramp, then a leg on which the contact
sticks), checked by following it with the frictional statics; docs/friction.md describes it and
`benchmarks/friction.py` measures it against the exact rod."""),
]

NOTEBOOKS = {
    "01_model_tour": tour,
    "02_gradient_checks": grad,
    "03_planning_behind_an_obstacle": planning,
    "04_batch_and_sweep": batch,
    "05_trajectories": trajectories,
    "06_differentiable_statics": diff,
    "07_friction": friction,
}
which = sys.argv[1:] or list(NOTEBOOKS)
unknown = sorted(set(which) - set(NOTEBOOKS))
if unknown:
    sys.exit(f"unknown notebook(s) {unknown}; choose from {list(NOTEBOOKS)}")
for name, cells in NOTEBOOKS.items():
    if name not in which:
        continue
    n = nb(cells)
    t0 = time.perf_counter()
    NotebookClient(n, timeout=300, kernel_name="python3").execute()
    nbf.write(n, Path(__file__).parent / f"{name}.ipynb")
    print(f"wrote {name} (executed in {time.perf_counter() - t0:.0f} s)")

"""Writes and executes the notebooks: python notebooks/build_notebooks.py [NAME ...]."""
from pathlib import Path
import sys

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
print(f"largest difference from the exact arc: {worst:.1e}")"""),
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
("md", """## Pressures: a calibrated bending module (report Fig. 6)
`smoothcurve.actuators` fits a module to bench data (here the synthetic example CSVs shipped in
`smoothcurve/examples/calibration`). With no load, the report measured the tip angle and the
lateral offset linear in the pressure difference P2 − P1, and the extension linear in the
total P1 + P2. The calibrated model shows the same: the angle is exactly linear (θ = d A (P2 −
P1) L / EI, nearly linear because L grows with P1 + P2 only), the extension is exactly linear."""),
("code", """from pathlib import Path
from smoothcurve import actuators

cal = actuators.calibrate(Path(actuators.__file__).parent / "examples" / "calibration")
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
print(f"extension: largest deviation from the line {np.max(np.abs(ext - np.polyval(slope, total))):.1e} m")"""),
]

grad = [
("md", """# 02 · Gradient checks

smoothcurve gives every derivative three ways: the analytic forms of the report's Appendix C
(corrected and generalised to n modes, `smoothcurve.analytic`), JAX autodiff, and finite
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
print("largest analytic-FD gap:      ", max(max(v) for v in fd.values()))"""),
("md", """## Where finite differences lose accuracy
Central differences have a truncation error ~h² and a rounding error ~ε/h: the error against
the exact (autodiff) derivative is smallest near h ≈ ε^(1/3) ≈ 6e-6 and grows on either side."""),
("code", """from smoothcurve._kinematics import _tip_pose

q = jnp.array([1.2, -0.7, 0.4, 1.1])
exact = np.asarray(jax.jacfwd(lambda q: _tip_pose(seg, q))(q))
steps = np.logspace(-12, -1, 45)
errs = []
for h in steps:
    cols = [(np.asarray(_tip_pose(seg, q.at[k].add(h))) - np.asarray(_tip_pose(seg, q.at[k].add(-h)))) / (2 * h)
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
print(f"best step {steps[np.argmin(errs)]:.1e} with error {errs.min():.1e}")"""),
("md", """## Checking the gradient of your own cost
Write the cost for one configuration with the model's kernels, then compare `jax.grad` with
central differences, or let `jax.test_util.check_grads` do it (it raises on a mismatch)."""),
("code", """target = jnp.array([0.6, 0.5, 1.0])

def my_cost(q):
    e = _tip_pose(seg, q) - target
    return jnp.sum(e**2) + 1e-3 * sc.potential_energy(seg, q)

q = jnp.array([0.9, 0.2, -0.1, 1.05])
g = jax.grad(my_cost)(q)
h = 1e-6
g_fd = np.array([(my_cost(q.at[k].add(h)) - my_cost(q.at[k].add(-h))) / (2 * h) for k in range(4)])
print("autodiff:", np.asarray(g))
print("central FD:", g_fd)
print(f"max difference: {np.max(np.abs(np.asarray(g) - g_fd)):.1e}")
check_grads(my_cost, (q,), order=2, modes=["fwd", "rev"])
print("check_grads passed (orders 1-2, forward and reverse)")"""),
]

import sys
which = sys.argv[1:] or ["01_model_tour", "02_gradient_checks"]
for name, cells in [("01_model_tour", tour), ("02_gradient_checks", grad)]:
    if name not in which:
        continue
    n = nb(cells)
    NotebookClient(n, timeout=300, kernel_name="python3").execute()
    nbf.write(n, Path(__file__).parent / f"{name}.ipynb")
    print("wrote", name)

"""Coulomb friction in the exact rod: where a tip pinned on a wall starts to slide.

    python benchmarks/exact_rod_friction.py [--mu 0.3] [--steps 20] [--final 3.5]

The case of tests/test_exact_rod_friction.py: a clamped rod of two 0.5 m modules (EI = 1 N m^2),
the base module's couple M ramped from rest to ``--final`` (the tip module has none), a wall
through the free tip at M = 2 N m with its outward normal at -70 degrees. Beyond M = 2 the tip
sticks where it touched until |f_t| = mu f_n. The onset couple is found twice:

- by shooting: :func:`smoothcurve.reference.slip_onset` (the ramp in ``--steps`` steps, the
  touchdown bracketed, then the onset bracketed between the last all-stick step and the
  first slipping one);
- by collocation: :func:`smoothcurve.reference.collocation.pinned_tip` (SciPy's solve_bvp on
  the pinned rod) and Brent's method on f_t / f_n - mu.

It also compares the pinned tip's force (f_n, f_t) at a couple between touchdown and onset,
and the sliding tip's (f_n, place along the wall) at ``--final``. Writes
``benchmarks/results/exact_rod_friction.md``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _machine import machine, write_result
from scipy.optimize import brentq

from smoothcurve.reference import exact_rod, slip_onset
from smoothcurve.reference.collocation import pinned_tip, sliding_tip

LENGTHS = [0.5, 0.5]  # m
EI = 1.0  # N m^2
M_TOUCH = 2.0  # N m


def wall():
    a = M_TOUCH * LENGTHS[0]
    p = np.array(
        [
            math.sin(a) / M_TOUCH + LENGTHS[1] * math.cos(a),
            (1 - math.cos(a)) / M_TOUCH + LENGTHS[1] * math.sin(a),
        ]
    )
    ang = math.radians(-70.0)
    n = np.array([math.cos(ang), math.sin(ang)])
    return p, n, np.array([-n[1], n[0]])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--mu", type=float, default=0.3)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--final", type=float, default=3.5, help="the ramp's last couple [N m]")
    ap.add_argument("--stick", type=float, default=2.6, help="a sticking couple [N m]")
    args = ap.parse_args()
    point, normal, tangent = wall()
    obstacle = {"type": "halfplane", "point": point.tolist(), "normal": normal.tolist()}

    t0 = time.perf_counter()
    on = slip_onset(LENGTHS, EI, [args.final, 0.0], [obstacle], args.mu, steps=args.steps)
    t_shoot = time.perf_counter() - t0
    m_shoot = on.load_factor * args.final if on.load_factor is not None else math.nan

    t0 = time.perf_counter()
    guess = [None]
    calls = [0]

    def excess(m):
        F, guess[0] = pinned_tip(LENGTHS, EI, [m, 0.0], point, guess=guess[0])
        calls[0] += 1
        return (tangent @ F) / (normal @ F) - args.mu

    for m in np.linspace(M_TOUCH, args.final, 8)[1:]:  # continuation from touchdown
        if excess(m) > 0:
            hi = m
            break
        lo = m
    else:
        lo = hi = math.nan
    m_bvp = brentq(excess, lo, hi, xtol=1e-12) if np.isfinite(hi) else math.nan
    t_bvp = time.perf_counter() - t0

    t0 = time.perf_counter()
    stick = exact_rod(LENGTHS, EI, [args.stick, 0.0], [obstacle], friction=args.mu)
    t_stick = time.perf_counter() - t0
    F, sol = pinned_tip(LENGTHS, EI, [args.stick, 0.0], point)
    (c,) = stick.contacts
    d_fn = abs(c.force - normal @ F) / abs(normal @ F)
    d_ft = abs(c.friction_force - tangent @ F) / abs(tangent @ F)

    t0 = time.perf_counter()
    final = exact_rod(LENGTHS, EI, [args.final, 0.0], [obstacle], friction=args.mu)
    t_final = time.perf_counter() - t0
    (cf,) = final.contacts
    fn, u, _ = sliding_tip(LENGTHS, EI, [args.final, 0.0], point, normal, tangent, args.mu, sol)
    u_shoot = tangent @ (cf.point - point)

    rel = abs(m_shoot - m_bvp) / m_bvp
    lines = [
        "# Coulomb friction in the exact rod: a tip pinned on a wall, and where it slides",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/exact_rod_friction.py --mu "
        f"{args.mu} --steps {args.steps} --final {args.final} --stick {args.stick}`.",
        "",
        "Rod: two 0.5 m modules, EI = 1 N m^2, clamped at the origin heading +x; the base "
        "module's couple M ramped from rest (the tip module has none). Wall: the half-plane "
        "through the free tip at M = 2 N m, outward normal at -70 deg. Shooting: "
        "`smoothcurve.reference.slip_onset` / `exact_rod(friction=mu)` (ramp from rest in "
        f"{args.steps} steps). Collocation: `smoothcurve.reference.collocation` (SciPy "
        "solve_bvp, tol 1e-10), Brent's method on f_t / f_n - mu.",
        "",
        "## The onset couple",
        "",
        "| mu | shooting M* [N m] | collocation M* [N m] | relative difference | "
        "shooting [s] | collocation [s] (solves) | status |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        f"| {args.mu} | {m_shoot:.10f} | {m_bvp:.10f} | {rel:.1e} | {t_shoot:.2f} | "
        f"{t_bvp:.2f} ({calls[0]}) | {'converged' if on.converged else on.message} |",
        "",
        "## The tip's force",
        "",
        "| M [N m] | state | f_n shooting [N] | f_t shooting [N] | relative difference to "
        "collocation (f_n, f_t) | tip along the wall: shooting, collocation [m] | "
        "exact_rod [s] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        f"| {args.stick} | {c.state} | {c.force:.10f} | {c.friction_force:.10f} | "
        f"{d_fn:.1e}, {d_ft:.1e} | {tangent @ (c.point - point):.2e}, 0 (pinned) | "
        f"{t_stick:.2f} |",
        f"| {args.final} | {cf.state} | {cf.force:.10f} | {cf.friction_force:.10f} | "
        f"{abs(cf.force - fn) / fn:.1e}, {abs(cf.friction_force - args.mu * fn) / fn:.1e} | "
        f"{u_shoot:.10f}, {u:.10f} | {t_final:.2f} |",
    ]
    write_result("exact_rod_friction.md", lines)


if __name__ == "__main__":
    main()

"""A rod whose tip rests on a wall, by collocation: an independent check of the shooting of
:func:`smoothcurve.reference.exact_rod` with friction.

The rod is the exact rod's (clamped at the origin heading +x, modules with constant EI and
actuator couples, no dead loads) with one force F at its free end, from a flat wall. Each
module is mapped onto tau in [0, 1] and carries the state (theta, m_F, x, y) with

    theta' = (M_a + m_F) / EI,   m_F' = -(t x F),   (x, y)' = (cos theta, sin theta),

joined continuously between the modules; SciPy's ``solve_bvp`` (4th-order Lobatto
collocation with its own mesh refinement) solves it with the unknown force as parameters.
It shares nothing with the shooting but the physics:

* :func:`pinned_tip`: the tip held at a point (a sticking tip): F is the unknown;
* :func:`sliding_tip`: the tip on the wall's line with the force on a given ray of the
  friction cone, F = f_n (n + ratio t) (a slipping tip: ratio = f_t / f_n = -mu sign(slip)):
  f_n and the tip's place along the line are the unknowns.
"""

from __future__ import annotations

import numpy as np

_TOL = 1e-10  # solve_bvp's relative tolerance of the collocation residuals
_NODES = 200_000


def _modules(lengths, EI, couples):
    lengths = np.atleast_1d(np.asarray(lengths, dtype=float))
    n = lengths.size
    EI = np.broadcast_to(np.asarray(EI, dtype=float), (n,))
    couples = np.broadcast_to(np.asarray(couples, dtype=float), (n,))
    return lengths, EI, couples


def _rhs(lengths, EI, couples, force):
    def f(_t, y, p):
        F = force(p)
        out = []
        for j, (lj, ej, mj) in enumerate(zip(lengths, EI, couples, strict=True)):
            th, m = y[4 * j], y[4 * j + 1]
            c, s = np.cos(th), np.sin(th)
            out += [lj * (mj + m) / ej, -lj * (c * F[1] - s * F[0]), lj * c, lj * s]
        return np.vstack(out)

    return f


def _joins(a, b, n):
    return [a[0], a[2], a[3]] + [
        b[4 * j + i] - a[4 * (j + 1) + i] for j in range(n - 1) for i in range(4)
    ]


def _start(lengths, EI, couples, t):
    """The free rod (arcs, no force) on each module's mesh."""
    rows, th0, x0, y0 = [], 0.0, 0.0, 0.0
    for lj, ej, mj in zip(lengths, EI, couples, strict=True):
        k = mj / ej
        s = lj * t
        th = th0 + k * s
        if k == 0:
            x, y = x0 + s * np.cos(th0), y0 + s * np.sin(th0)
        else:
            x = x0 + (np.sin(th) - np.sin(th0)) / k
            y = y0 - (np.cos(th) - np.cos(th0)) / k
        rows += [th, 0.0 * t, x, y]
        th0, x0, y0 = th[-1], x[-1], y[-1]
    return np.vstack(rows)


def _solve(lengths, EI, couples, force, tip_bc, p0, guess, tol, start=None):
    from scipy.integrate import solve_bvp

    lengths, EI, couples = _modules(lengths, EI, couples)
    n = lengths.size
    if guess is not None:
        t = guess.x
        y, p = guess.y, (guess.p if start is None else np.asarray(start, dtype=float))
    else:
        t = np.linspace(0.0, 1.0, 41)
        y, p = _start(lengths, EI, couples, t), np.asarray(p0, dtype=float)

    def bc(a, b, q):
        return np.array(_joins(a, b, n) + tip_bc(b[4 * (n - 1) :], q))

    sol = solve_bvp(_rhs(lengths, EI, couples, force), bc, t, y, p=p, tol=tol, max_nodes=_NODES)
    if not sol.success:
        raise RuntimeError(f"solve_bvp did not converge: {sol.message}")
    return sol


def pinned_tip(lengths, EI, couples, point, guess=None, tol: float = _TOL):
    """The rod with its tip held at ``point`` [m].

    Args:
        lengths, EI, couples: the modules' lengths [m], bending stiffnesses [N m^2] and
            actuator couples [N m], as for :func:`exact_rod`.
        point: where the tip is held [m], shape (2,).
        guess: a previous result of this function to start from (a nearby problem).
        tol: solve_bvp's tolerance.

    Returns:
        (F, sol): the force on the rod at its tip [N], shape (2,), and solve_bvp's result
        (``sol.sol(tau)`` the states of the modules on tau in [0, 1]).
    """
    P = np.asarray(point, dtype=float)

    def tip(b, q):
        return [b[1], b[2] - P[0], b[3] - P[1]]

    sol = _solve(lengths, EI, couples, lambda q: q, tip, [0.0, 0.0], guess, tol)
    return np.array(sol.p), sol


def sliding_tip(
    lengths, EI, couples, point, normal, tangent, ratio, guess=None, start=None, tol=_TOL
):
    """The rod with its tip on the wall's line through ``point`` and the force
    F = f_n (normal + ratio tangent) there.

    Args:
        lengths, EI, couples: as for :func:`pinned_tip`.
        point: a point of the wall's line [m], shape (2,).
        normal: the wall's outward unit normal, shape (2,).
        tangent: the wall's unit tangent (either sense), shape (2,).
        ratio: f_t / f_n [-] (a slipping tip: -mu sign(slip along ``tangent``)).
        guess: a solve_bvp result (of this function or of :func:`pinned_tip`) whose states
            to start from.
        start: ``(f_n [N], u [m])`` to start from, in place of ``guess``'s.
        tol: solve_bvp's tolerance.

    Returns:
        (f_n [N], u [m], sol): the normal force, the tip's place ``point + u tangent`` and
        solve_bvp's result.
    """
    P = np.asarray(point, dtype=float)
    n = np.asarray(normal, dtype=float)
    tt = np.asarray(tangent, dtype=float)
    direction = n + float(ratio) * tt

    def tip(b, q):
        return [b[1], b[2] - P[0] - q[1] * tt[0], b[3] - P[1] - q[1] * tt[1]]

    p0 = [0.0, 0.0] if start is None else start
    sol = _solve(lengths, EI, couples, lambda q: q[0] * direction, tip, p0, guess, tol, start)
    return float(sol.p[0]), float(sol.p[1]), sol

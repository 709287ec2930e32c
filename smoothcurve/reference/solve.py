"""The exact rod of model.md §11 with its frictionless contacts: the dense evaluation of a
solved rod, the gap's refined local minima, the primal active set, its fallbacks (growing
obstacles, continuation), the solved rod as a :class:`RodSolution` and the checks of the
arguments that :func:`smoothcurve.reference.exact_rod` shares with the friction. The method
is described in :mod:`smoothcurve.reference`."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .obstacles import (
    _gap_of,
    _outward_normal,
    _param_of,
    _surface,
)
from .rod import (
    _F_TOL,
    _MAX_SHOTS,
    _PEN_TOL,
    Contact,
    RodSolution,
    _forces,
    _integrate,
    _OutOfShots,
    _Rod,
    _root,
    _slip,
    _state_at,
)

# ---- dense evaluation and the gap -----------------------------------------------------------


class _Dense:
    """The solved rod, evaluated anywhere on [0, L]."""

    def __init__(self, pieces, length):
        self.length = length
        self.steps = []  # (s0, s1, couple, method, Taylor coefficients or DOP853 dense output)
        for _a, _b, couple, method, steps in pieces:
            for s0, s1, c in steps:
                self.steps.append((s0, s1, couple, method, c))
        self.starts = np.array([st[0] for st in self.steps])

    def __call__(self, s):
        """(theta, m, x, y) at arc positions s [m] (array), m the total bending moment."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = np.empty((4, s.size))
        idx = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.steps) - 1)
        for i in np.unique(idx):
            sel = idx == i
            s0, _s1, couple, method, c = self.steps[i]
            if method == "taylor":
                u = s[sel] - s0
                vals = [np.polynomial.polynomial.polyval(u, ck) for ck in c]
            else:
                vals = list(c(s[sel]))
            out[0, sel], out[1, sel] = vals[0], vals[1] + couple
            out[2, sel], out[3, sel] = vals[2], vals[3]
        return out


def _refined_minimum(f, lo: float, hi: float, xatol: float, k: int = 32):
    """A local minimum of the vectorized ``f`` on [lo, hi], by repeated sampling: ``k + 1``
    points a round, then the two spacings around the smallest, until they span ``xatol``.
    Returns (x, f(x))."""
    while True:
        v = np.linspace(lo, hi, k + 1)
        g = f(v)
        i = int(np.argmin(g))
        if hi - lo <= xatol:
            return float(v[i]), float(g[i])
        lo, hi = v[max(i - 1, 0)], v[min(i + 1, k)]


def _gap_minima(rod: _Rod, dense: _Dense, n: int):
    """Per obstacle: refined local minima of the gap, [(s, gap, at_end)], and the sample gaps."""
    lt = rod.length
    s = np.linspace(0.0, lt, n)
    _, _, x, y = dense(s)
    found = []
    for k in range(rod.radii.size):

        def gap(v, k=k):
            _, _, px, py = dense(v)
            return _gap_of(rod, k, px, py)

        g = _gap_of(rod, k, x, y)
        gp = np.concatenate([[np.inf], g, [np.inf]])
        loc = np.nonzero((gp[1:-1] <= gp[:-2]) & (gp[1:-1] <= gp[2:]))[0]
        minima = []
        for i in loc:
            lo, hi = s[max(i - 1, 0)], s[min(i + 1, n - 1)]
            cand = [_refined_minimum(gap, lo, hi, 1e-13 * lt)]
            cand.append((s[i], float(g[i])))
            if i == n - 1:
                cand.append((lt, float(gap(lt)[0])))
            sm, gm = min(cand, key=lambda t: t[1])
            minima.append((sm, gm, bool(sm >= lt * (1 - 1e-9))))
        found.append((minima, g))
    return found, s


def _penetrations(rod: _Rod, dense: _Dense, contacts, n: int):
    """New contacts: the deepest point of each region where the rod penetrates an obstacle."""
    lt = rod.length
    found, s = _gap_minima(rod, dense, n)
    new = []
    for k, (minima, g) in enumerate(found):
        deep = [m for m in minima if m[1] < -_PEN_TOL * lt]
        # group minima that lie in one penetrating region (all samples between them < 0)
        regions = []
        for m in sorted(deep):
            if regions:
                prev = regions[-1][-1]
                between = (s > prev[0]) & (s < m[0])
                if np.all(g[between] < 0):
                    regions[-1].append(m)
                    continue
            regions.append([m])
        for reg in regions:
            sm, gm, at_end = min(reg, key=lambda t: t[1])
            same = [
                c
                for c in contacts
                if c["obstacle"] == k and abs(c["s"] - sm) < 1e-6 * lt and c["at_tip"] == at_end
            ]
            if same:
                continue  # a numerical artefact next to an existing contact
            _, _, px, py = dense(sm)
            psi = _param_of(rod, k, (px[0], py[0]))
            s_new = lt if at_end else sm
            new.append(
                {"obstacle": k, "at_tip": at_end, "s": s_new, "psi": psi, "f": 0.0, "gap": gm}
            )
    return new


def _min_gap(rod: _Rod, dense: _Dense, n: int) -> float:
    if rod.radii.size == 0:
        return math.inf
    found, _ = _gap_minima(rod, dense, n)
    return float(min(min([m[1] for m in minima] + [g.min()]) for minima, g in found))


# ---- active set, continuation ---------------------------------------------------------------


def _active_set(rod: _Rod, lam, mf0, contacts, method, n_check, max_iter=40, depth=0):
    """Primal active set at load scale lam. Returns (ok, mf0, contacts, residual, message)."""
    lt, ei = rod.length, rod.ei_ref
    contacts = [dict(c) for c in contacts]
    res = math.nan
    before = None  # the last consistent state and its penetrations, before adding a contact
    for _ in range(max_iter):
        ok, mf0_new, new_contacts, res = _root(rod, lam, mf0, contacts, method)
        if not ok:
            if before is not None and depth < 2:
                out = _inflate(rod, lam, *before, method, n_check, depth)
                if out[0]:
                    return out
            return False, mf0, contacts, res, f"shooting did not converge (residual {res:.2e})"
        mf0, contacts, before = mf0_new, new_contacts, None
        changed = False
        for c in contacts:  # a contact that slid past the free end sits on the end
            if not c["at_tip"] and c["s"] > lt:
                c["at_tip"], c["s"], changed = True, lt, True
        kept = [c for c in contacts if c["at_tip"] or c["s"] > 0]
        changed |= len(kept) != len(contacts)
        contacts = kept
        if changed:
            continue
        pulls = [c for c in contacts if c["f"] < -_F_TOL * ei / lt**2]
        if pulls:
            worst = min(pulls, key=lambda c: c["f"])
            contacts = [c for c in contacts if c is not worst]
            continue
        if rod.radii.size == 0:
            return True, mf0, contacts, res, "converged"
        at, _, pieces = _integrate(rod, lam, mf0, _forces(rod, lam, contacts), method, True)
        new = _penetrations(rod, _Dense(pieces, lt), contacts, n_check)
        if not new:
            return True, mf0, contacts, res, "converged"
        depths = {}
        for c in new:
            depths[c["obstacle"]] = max(depths.get(c["obstacle"], 0.0), -c["gap"])
        before = (mf0, [dict(c) for c in contacts], depths)
        contacts = contacts + [min(new, key=lambda c: c["gap"])]  # the deepest first
    return False, mf0, contacts, res, "the active set did not settle"


def _inflate(rod: _Rod, lam, mf0, contacts, depths, method, n_check, depth):
    """Fallback when a new contact does not converge: grow the penetrated obstacles from
    radii at which the current rod just clears them to their full radii, solving as they grow.
    """
    lt = rod.length

    def grown(tau):
        radii, centres = rod.radii.copy(), rod.centres.copy()
        for k, d in depths.items():
            if rod.kinds[k] == "circle":
                radii[k] = max(radii[k] - (1 - tau) * (d + _PEN_TOL * lt), 0.05 * radii[k])
            else:  # a half-plane's boundary moves back into the obstacle
                centres[k] = centres[k] - (1 - tau) * (d + _PEN_TOL * lt) * rod.normals[k]
        return replace(rod, radii=radii, centres=centres, shots=rod.shots)

    tau, dtau, state = 0.0, 0.25, (mf0, contacts)
    out = (False, mf0, contacts, math.nan, "")
    while tau < 1.0:
        nxt = min(1.0, tau + dtau)
        out = _active_set(grown(nxt), lam, *state, method, n_check, depth=depth + 1)
        if out[0]:
            tau, state, dtau = nxt, out[1:3], min(2 * dtau, 0.5)
        else:
            dtau /= 2
            if dtau < 1.0 / 32:
                return False, *state, out[3], "growing the obstacles into place stalled"
    return out


def _load_steps(rod: _Rod) -> int:
    if rod.load_F.size == 0:
        return 1
    lt = rod.length
    arm = float(np.sum(np.hypot(*rod.load_F.T))) * lt**2 / float(rod.EI.min())
    return int(min(max(math.ceil(arm / 1.5), 1), 60))


def _free_solution(rod: _Rod, method):
    """The contact-free rod by continuation in the load scale, from the straight rod."""
    n = _load_steps(rod)
    mf0, res = 0.0, 0.0
    if rod.load_F.size == 0:
        return True, 0.0, 0.0  # m_F = 0: every module is an arc
    prev = None
    for i in range(1, n + 1):
        lam = i / n
        guess = mf0 if prev is None else 2 * mf0 - prev  # secant predictor
        ok, m_new, _, res = _root(rod, lam, guess, [], method)
        if not ok:
            ok, m_new, _, res = _root(rod, lam, mf0, [], method)
        if not ok:
            return False, mf0, res
        prev, mf0 = mf0, m_new
    return True, mf0, res


def _continuation(rod: _Rod, method, n_check, steps=10):
    """Loads, couples and contacts together, ramped from zero (a fallback)."""
    lam, mf0, contacts = 0.0, 0.0, []
    dlam = 1.0 / steps
    res, msg = math.nan, ""
    while lam < 1.0:
        nxt = min(1.0, lam + dlam)
        ok, m_new, c_new, res, msg = _active_set(rod, nxt, mf0, contacts, method, n_check)
        if ok:
            lam, mf0, contacts = nxt, m_new, c_new
            dlam = min(2 * dlam, 0.25)
        else:
            dlam /= 2
            if dlam < 1.0 / 64:
                return False, mf0, contacts, res, f"continuation stalled at {lam:.4f}: {msg}"
    return True, mf0, contacts, res, msg


def _solve(rod: _Rod, guess, method, n_check):
    """Warm start from a guess, else contact-free rod + active set, else continuation."""
    lt = rod.length
    if guess is not None:
        mf0 = guess.base_moment - rod.couples[0]
        start = []
        for c in guess.contacts:
            if not 0 <= c.obstacle < rod.radii.size:
                continue
            start.append(
                {
                    "obstacle": int(c.obstacle),
                    "at_tip": bool(c.at_tip),
                    "s": float(min(c.s, lt)),
                    "psi": _param_of(rod, c.obstacle, c.point),
                    "f": float(c.force),
                }
            )
        out = _active_set(rod, 1.0, mf0, start, method, n_check)
        if out[0]:
            return out
    ok, mf0, res = _free_solution(rod, method)
    if not ok:
        return False, mf0, [], res, "the contact-free rod did not converge"
    out = _active_set(rod, 1.0, mf0, [], method, n_check)
    if out[0]:
        return out
    alt = _continuation(rod, method, n_check)
    return alt if alt[0] else out


def _solution(rod: _Rod, out, method, n_samples: int, n_check: int, mu) -> RodSolution:
    """The :class:`RodSolution` of a solved (or failed) rod: dense samples, contacts, checks
    and what it was solved for."""
    ok, mf0, contacts, res, msg = out
    lt = rod.length
    forces = _forces(rod, 1.0, contacts)
    at, _, pieces = _integrate(rod, 1.0, mf0, forces, method, dense=True)
    dense = _Dense(pieces, lt)
    s = np.linspace(0.0, lt, n_samples)
    th, m, x, y = dense(s)
    th_l, _, x_l, y_l = at[lt]
    out_contacts = []
    for c in sorted(contacts, key=lambda c: c["s"]):
        out_contacts.append(_contact(rod, at, c))
    min_gap = _min_gap(rod, dense, n_check)
    pulls = any(c.force < -_F_TOL * rod.ei_ref / lt**2 for c in out_contacts)
    if ok and pulls:
        ok, msg = False, "a contact pulls"
    if ok and min_gap < -1e-9 * lt:
        ok, msg = False, f"the rod penetrates an obstacle by {-min_gap:.3e} m"
    return RodSolution(
        s=s,
        points=np.stack([x, y], axis=1),
        heading=th,
        moment=m,
        tip_pose=np.array([x_l, y_l, th_l]),
        base_moment=float(rod.couples[0] + mf0),
        contacts=out_contacts,
        min_gap=min_gap,
        residual=float(res),
        converged=bool(ok),
        message=msg,
        lengths=np.diff(rod.bounds),
        EI=rod.EI.copy(),
        couples=rod.couples.copy(),
        loads=tuple((float(a), F.copy()) for a, F in zip(rod.load_s, rod.load_F, strict=True)),
        friction=np.asarray(mu, dtype=float).copy(),
    )


def _contact(rod: _Rod, at, c) -> Contact:
    """A solved contact (a dict of the shooting's unknowns) as a :class:`Contact`."""
    k = c["obstacle"]
    thc, _, xc, yc = _state_at(at, c["s"])
    p = np.array([xc, yc])
    if rod.kinds[k] == "circle":
        rel = p - rod.centres[k]
        normal = rel / np.hypot(*rel)
    else:
        normal = _outward_normal(rod, k, p)
    _, _, ccw = _surface(rod, k, c["psi"])
    ccw = np.asarray(ccw)
    fr = c.get("fr")
    if fr is not None:
        o = fr["orient"]
    else:
        o = 1.0 if math.cos(thc) * ccw[0] + math.sin(thc) * ccw[1] >= 0 else -1.0
    lt = rod.length

    def coordinate(psi):
        if rod.kinds[k] == "circle":
            return float(o * rod.radii[k] * math.remainder(psi, 2 * math.pi))
        return float(o * psi)

    sigma = 1.0 if c["at_tip"] else float(c["s"]) / lt
    extra = {}
    if fr is not None:
        psi0, sigma0, length0 = fr["start"]
        start = dict(c, fr=dict(fr, anchor=(psi0, sigma0), length=length0))
        extra = {
            "friction_force": float(c["ft"]),
            "state": "stick" if fr["mode"] == "stick" else "slip",
            "slip": float(_slip(rod, start)),
            "anchor": (coordinate(psi0), float(sigma0)),
        }
    return Contact(
        float(c["s"]),
        float(c["f"]),
        int(k),
        p,
        float(thc),
        normal,
        bool(c["at_tip"]),
        tangent=o * ccw,
        surface=coordinate(c["psi"]),
        arc_fraction=sigma,
        **extra,
    )


def friction_array(friction, n_obstacles: int) -> np.ndarray:
    """The friction coefficient mu [-] of each obstacle, shape (n_obstacles,), from a number or
    one per obstacle; mu must be finite and >= 0."""
    try:
        mu = np.asarray(friction, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"friction must be a number or one per obstacle, got {friction!r}"
        ) from err
    if mu.ndim > 1:
        raise ValueError(f"friction must be a number or a 1-D sequence, got shape {mu.shape}")
    if mu.ndim == 1 and mu.size != n_obstacles:
        raise ValueError(
            f"friction needs one coefficient per obstacle ({n_obstacles}), got {mu.size}"
        )
    if not np.all(np.isfinite(mu)):
        raise ValueError(f"friction must be finite, got {friction!r}")
    if np.any(mu < 0):
        raise ValueError(f"friction coefficients must be >= 0, got {friction!r}")
    return np.broadcast_to(mu, (n_obstacles,)).astype(float)


def check_samples(n_samples) -> int:
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    return int(n_samples)


def check_steps(steps) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    return int(steps)


def check_method(method) -> None:
    if method not in ("taylor", "dop853"):
        raise ValueError(f"method must be 'taylor' or 'dop853', got {method!r}")


def solve_or_give_up(solve, rod: _Rod, method: str):
    """Run ``solve()`` (returning (ok, mf0, contacts, res, msg)); when it runs out of shots,
    the contact-free shape instead."""
    try:
        return solve()
    except _OutOfShots:
        ok, mf0, contacts, res = False, 0.0, [], math.nan
        msg = f"gave up after {_MAX_SHOTS} shots (the contact-free shape is returned)"
        if rod.load_F.size:
            rod.shots[0] = 0
            try:
                _, mf0, _ = _free_solution(rod, method)
            except _OutOfShots:  # pragma: no cover
                mf0 = 0.0
        return ok, mf0, contacts, res, msg

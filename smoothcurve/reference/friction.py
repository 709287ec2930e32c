"""Coulomb friction for the exact rod (see :mod:`smoothcurve.reference`): the load step from
one equilibrium to the next with its stick/slip active set and its touchdowns, the ramp from
rest, and :func:`slip_onset`.

A contact with friction carries one more unknown, the tangential force f_t [N] along the
obstacle's tangent t_obs, and one more condition: no slip since its anchor (stick) or f_t on
the edge of the friction cone against the slip (slip). Its law rides along with it as a dict
``fr``: ``mode`` ("stick" or "slip"), ``dir`` (the sign of the slip, in slip), ``mu``,
``orient`` (t_obs = orient times the obstacle's counter-clockwise tangent), ``anchor``
(psi_0, sigma_0) and ``length`` (the rod's length there, for L_bar) where the slip is
measured from, and ``start`` (psi, sigma, length) where the load step began for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .obstacles import (
    _param_of,
    _surface,
)
from .rod import (
    _F_TOL,
    _PEN_TOL,
    Contact,
    RodSolution,
    _forces,
    _integrate,
    _make_rod,
    _OutOfShots,
    _Rod,
    _root,
    _slip,
)
from .solve import (
    _active_set,
    _Dense,
    _gap_minima,
    _solution,
    check_method,
    check_samples,
    check_steps,
    friction_array,
)

_CONE_TOL = 1e-12  # |f_t| beyond mu f_n that makes a sticking contact slip, relative
_PATTERN_ITER = 40  # stick/slip rounds per solve
_MAX_TOUCHDOWNS = 20  # new contacts one load step may meet
_TOUCH_XTOL = 1e-12  # the touchdown's position in the step, as a fraction of it


class _Failed(Exception):
    def __init__(self, out):
        super().__init__(out[4])
        self.out = out


def _interpolate(r0: _Rod, r1: _Rod, t: float, shots: list) -> _Rod:
    """The rod at ``t`` in [0, 1] of the linear interpolation from ``r0`` to ``r1``: module
    lengths, stiffnesses and couples, and the loads (``r0``'s fade out and ``r1``'s in, or,
    where both have the same load positions, each load's force interpolated); ``r1``'s
    obstacles."""
    if t == 1.0:
        return replace(r1, shots=shots)
    bounds = np.concatenate(
        [[0.0], np.cumsum((1 - t) * np.diff(r0.bounds) + t * np.diff(r1.bounds))]
    )
    if t == 0.0:
        bounds = r0.bounds
    if r0.load_s.shape == r1.load_s.shape and np.array_equal(r0.load_s, r1.load_s):
        load_s, load_F = r1.load_s, (1 - t) * r0.load_F + t * r1.load_F
    else:
        load_s = np.concatenate([r0.load_s, r1.load_s])
        load_F = np.concatenate([(1 - t) * r0.load_F, t * r1.load_F]).reshape(-1, 2)
    return replace(
        r1,
        bounds=bounds,
        EI=(1 - t) * r0.EI + t * r1.EI,
        couples=(1 - t) * r0.couples + t * r1.couples,
        load_s=load_s,
        load_F=load_F,
        shots=shots,
    )


def _sigma(rod: _Rod, c) -> float:
    return 1.0 if c["at_tip"] else c["s"] / rod.length


def _anchored(rod: _Rod, contacts, start: bool = False):
    """The contacts with their anchors at where they are now (and, with ``start``, the step's
    start there too)."""
    out = []
    for c in contacts:
        fr = dict(c["fr"], anchor=(c["psi"], _sigma(rod, c)), length=rod.length)
        if start:
            fr["start"] = (c["psi"], _sigma(rod, c), rod.length)
        out.append(dict(c, fr=fr))
    return out


def _law(mu: float, orient: float, psi: float, sigma: float, length: float, mode="stick", d=0.0):
    if mu == 0.0:
        mode, d = "slip", 0.0  # frictionless: f_t = 0
    return {
        "mode": mode,
        "dir": d,
        "mu": float(mu),
        "orient": orient,
        "anchor": (psi, sigma),
        "length": length,
        "start": (psi, sigma, length),
    }


def _orient(rod: _Rod, k: int, psi: float, heading: float) -> float:
    """The sense of t_obs: +1 where the rod's tangent runs with the obstacle's
    counter-clockwise tangent, else -1."""
    _, _, ccw = _surface(rod, k, psi)
    return 1.0 if math.cos(heading) * ccw[0] + math.sin(heading) * ccw[1] >= 0 else -1.0


def _continued_root(rod_at, t: float, t_base: float, mf0, contacts, method):
    """:func:`_root` at ``rod_at(t)`` from the start (mf0, contacts) of the sub-step at
    ``t_base``; where it does not converge, the same equations (the same anchors and laws)
    solved at 2, 4, ... points of the sub-step in turn, each from the last, as a continuation.
    Returns (ok, mf0, contacts, residual)."""
    ok, m, cs, res = _root(rod_at(t), 1.0, mf0, contacts, method)
    if ok or t == t_base:
        return ok, m, cs, res
    for n in (2, 4, 8, 16):
        m_, cs_ = mf0, contacts
        for i in range(1, n + 1):
            ok, m_, cs_, r_ = _root(rod_at(t_base + (t - t_base) * i / n), 1.0, m_, cs_, method)
            if not ok:
                break
        if ok:
            return True, m_, cs_, r_
    return False, m, cs, res


def _pattern(rod_at, t, t_base, mf0, contacts, method, allow_slip: bool = True):
    """Solve at ``rod_at(t)``, from the start (mf0, contacts) of the sub-step at ``t_base``,
    for a fixed set of contacts with the stick/slip active set; a contact that pulls
    separates. Returns (ok, mf0, contacts, residual, message)."""
    rod = rod_at(t)
    lt, ei = rod.length, rod.ei_ref
    contacts = [dict(c) for c in contacts]
    seen = set()
    res = math.nan
    for _ in range(_PATTERN_ITER):
        ok, m, cs, res = _continued_root(rod_at, t, t_base, mf0, contacts, method)
        if not ok:
            return False, mf0, contacts, res, f"shooting did not converge (residual {res:.2e})"
        changed = False
        for c in cs:  # a contact that slid past the free end sits on the end
            if not c["at_tip"] and c["s"] > lt:
                c["at_tip"], c["s"], changed = True, lt, True
        kept = [c for c in cs if c["at_tip"] or c["s"] > 0]
        changed |= len(kept) != len(cs)
        if changed:
            mf0, contacts = m, kept
            continue
        # a sticking contact that pulls is outside its cone: it slips first (below), and
        # separates only if it still pulls when slipping
        pulls = [
            c for c in cs
            if c["f"] < -_F_TOL * ei / lt**2
            and not (allow_slip and c["fr"]["mu"] > 0.0 and c["fr"]["mode"] == "stick")
        ]  # fmt: skip
        if pulls:  # it separates: f_n = f_t = 0
            worst = min(pulls, key=lambda c: c["f"])
            mf0, contacts = m, [c for c in cs if c is not worst]
            continue
        for c in cs:
            fr = c["fr"]
            if fr["mu"] == 0.0:
                continue
            if fr["mode"] == "stick":
                bound = fr["mu"] * c["f"]
                if allow_slip and abs(c["ft"]) > bound + _CONE_TOL * max(bound, ei / lt**2):
                    d = -1.0 if c["ft"] > 0 else 1.0  # the slip runs against the trial f_t
                    c["fr"] = dict(fr, mode="slip", dir=d)
                    c["ft"] = -d * bound
                    changed = True
            elif _slip(rod, c) * fr["dir"] <= 0.0:  # the slip would run with f_t
                c["fr"] = dict(fr, mode="stick", dir=0.0)
                changed = True
        if not changed:
            return True, m, cs, res, "converged"
        key = tuple((c["obstacle"], c["at_tip"], c["fr"]["mode"], c["fr"]["dir"]) for c in cs)
        if key in seen:
            return False, m, cs, res, "the stick/slip pattern cycles"
        seen.add(key)
        mf0, contacts = m, cs
    return False, mf0, contacts, res, "the stick/slip pattern did not settle"


def _nearest(rod: _Rod, mf0, contacts, method, n_check):
    """The rod's smallest gap [m] to an obstacle away from its contacts, and where:
    (gap, (obstacle, s [m], at_end, heading [rad], point)) or (inf, None)."""
    lt = rod.length
    if rod.radii.size == 0:
        return math.inf, None
    _, _, pieces = _integrate(rod, 1.0, mf0, _forces(rod, 1.0, contacts), method, True)
    dense = _Dense(pieces, lt)
    found, _ = _gap_minima(rod, dense, n_check)
    best, where = math.inf, None
    for k, (minima, _g) in enumerate(found):
        for sm, gm, at_end in minima:
            if any(
                c["obstacle"] == k and c["at_tip"] == at_end and abs(c["s"] - sm) < 1e-6 * lt
                for c in contacts
            ):
                continue  # an existing contact
            if gm < best:
                th, _, px, py = dense(sm)
                best, where = gm, (k, float(sm), at_end, float(th[0]), (px[0], py[0]))
    return best, where


def _step(r0: _Rod, r1: _Rod, mf0, contacts, mu, method, n_check, allow_slip=True):
    """One load step from the equilibrium (mf0, contacts) of ``r0`` to ``r1``, along their
    linear interpolation. A contact new in the step touches down where the rod first reaches
    its obstacle, located by Brent's bracketing method on the gap to ``_TOUCH_XTOL`` of the
    step; the step goes on from that equilibrium, the new contact sticking at its touchdown
    point. Returns (ok, mf0, contacts, residual, message)."""
    shots = [0]

    def rod_at(t):
        return _interpolate(r0, r1, t, shots)

    base_t, base = 0.0, rod_at(0.0)
    contacts = _anchored(base, contacts, start=True)
    try:
        for _ in range(_MAX_TOUCHDOWNS):
            end = rod_at(1.0)
            out = _pattern(rod_at, 1.0, base_t, mf0, contacts, method, allow_slip)
            if not out[0]:
                return out
            gap, _ = _nearest(end, out[1], out[2], method, n_check)
            if gap >= -_PEN_TOL * end.length:
                return out
            cache = {}

            def g(t, mf0=mf0, contacts=contacts, cache=cache, base_t=base_t):
                r = rod_at(t)
                o = _pattern(rod_at, t, base_t, mf0, contacts, method, allow_slip)
                if not o[0]:
                    raise _Failed(o)
                cache[t] = (r, o, _nearest(r, o[1], o[2], method, n_check))
                return cache[t][2][0] / r.length

            if g(base_t) <= 0.0:
                t_touch = base_t
            else:
                from scipy.optimize import brentq

                t_touch = brentq(g, base_t, 1.0, xtol=_TOUCH_XTOL, rtol=4 * np.finfo(float).eps)
                if t_touch not in cache:
                    g(t_touch)
            r, o, (_, where) = cache[t_touch]
            k, s_new, at_end, heading, point = where
            psi = _param_of(r, k, point)
            new = {
                "obstacle": k,
                "at_tip": at_end,
                "s": r.length if at_end else s_new,
                "psi": psi,
                "f": 0.0,
                "ft": 0.0,
            }
            new["fr"] = _law(mu[k], _orient(r, k, psi, heading), psi, _sigma(r, new), r.length)
            base_t, mf0 = t_touch, o[1]
            contacts = _anchored(r, o[2]) + [new]
        return False, mf0, contacts, math.nan, "too many touchdowns in one load step"
    except _Failed as err:
        return err.out


def _rest(rod: _Rod) -> _Rod:
    """The rod unloaded: no couples, the loads (at their positions) at zero."""
    return replace(rod, couples=0.0 * rod.couples, load_F=0.0 * rod.load_F, shots=[0])


def _rest_state(rod: _Rod, mu, method, n_check):
    """The equilibrium at rest (the straight rod, or what obstacles across it make of it),
    its contacts sticking."""
    rest = _rest(rod)
    ok, mf0, contacts, res, msg = _active_set(rest, 1.0, 0.0, [], method, n_check)
    out = []
    for c in contacts:
        c = dict(c, ft=0.0)
        at, _, _ = _integrate(rest, 1.0, mf0, _forces(rest, 1.0, contacts), method)
        heading = at[c["s"]][0] if c["s"] > 0 else 0.0
        orient = _orient(rest, c["obstacle"], c["psi"], heading)
        c["fr"] = _law(mu[c["obstacle"]], orient, c["psi"], _sigma(rest, c), rest.length)
        out.append(c)
    return ok, mf0, out, res, msg


def _ramp(rod: _Rod, mu, steps: int, method, n_check, stop=None):
    """The ramp from rest in ``steps`` equal steps. Returns the last step's (ok, mf0,
    contacts, residual, message), its load factor and the previous step's, and that step's
    start state; ``stop(out)`` true ends the ramp there."""
    rest = _rest(rod)
    out = _rest_state(rod, mu, method, n_check)
    if not out[0]:
        return out, 0.0, 0.0, out
    lam0 = 0.0
    for i in range(1, steps + 1):
        lam = i / steps
        before = out
        ra = _interpolate(rest, rod, lam0, [0])
        rb = _interpolate(rest, rod, lam, [0])
        out = _step(ra, rb, before[1], before[2], mu, method, n_check)
        if not out[0]:
            msg = f"step {i} of {steps} (load factor {lam:.4g}): {out[4]}"
            return (False, *out[1:4], msg), lam, lam0, before
        if stop is not None and stop(out):
            return out, lam, lam0, before
        lam0 = lam
    return out, 1.0, lam0, before


def _previous_state(previous: RodSolution, rod: _Rod, mu):
    """The rod ``previous`` was solved for (with ``rod``'s obstacles) and its equilibrium as
    the start of a load step."""
    if previous.lengths is None or previous.couples is None or previous.friction is None:
        raise ValueError("previous does not record what it was solved for (lengths, couples)")
    if np.size(previous.lengths) != rod.EI.size:
        raise ValueError(
            f"previous has {np.size(previous.lengths)} modules, this rod {rod.EI.size}"
        )
    if np.size(previous.friction) != rod.radii.size:
        raise ValueError(
            f"previous was solved for {np.size(previous.friction)} obstacles, this call has "
            f"{rod.radii.size}"
        )
    if not previous.converged:
        raise ValueError(f"previous is not an equilibrium: {previous.message}")
    loads = [(s, F) for s, F in previous.loads]
    r0 = _make_rod(previous.lengths, previous.EI, previous.couples, (), loads)
    r0 = replace(
        rod,
        bounds=r0.bounds,
        EI=r0.EI,
        couples=r0.couples,
        load_s=r0.load_s,
        load_F=r0.load_F,
        shots=[0],
    )
    contacts = []
    for c in previous.contacts:
        k = int(c.obstacle)
        psi = _param_of(r0, k, c.point)
        if c.tangent is not None:
            _, _, ccw = _surface(r0, k, psi)
            orient = 1.0 if float(np.dot(c.tangent, ccw)) >= 0 else -1.0
        else:
            orient = _orient(r0, k, psi, c.heading)
        ft = float(c.friction_force)
        slipping = c.state == "slip" and previous.friction[k] > 0 and ft != 0.0
        d = (-1.0 if ft > 0 else 1.0) if slipping else 0.0
        entry = {
            "obstacle": k,
            "at_tip": bool(c.at_tip),
            "s": r0.length if c.at_tip else float(c.s),
            "psi": psi,
            "f": float(c.force),
            "ft": ft if mu[k] > 0 else 0.0,
        }
        entry["fr"] = _law(
            mu[k], orient, psi, _sigma(r0, entry), r0.length, "slip" if slipping else "stick", d
        )
        contacts.append(entry)
    mf0 = float(previous.base_moment - previous.couples[0])
    return r0, mf0, contacts


def friction_solve(rod: _Rod, mu, previous, steps: int, method, n_check):
    """The equilibrium with friction: one load step from ``previous``, or the ramp from rest.
    Returns (ok, mf0, contacts, residual, message)."""
    try:
        if previous is None:
            out, _, _, _ = _ramp(rod, mu, steps, method, n_check)
            return out
        r0, mf0, contacts = _previous_state(previous, rod, mu)
        return _step(r0, rod, mf0, contacts, mu, method, n_check)
    except _OutOfShots:
        return False, 0.0, [], math.nan, "gave up: a load step ran out of shots"


@dataclass(frozen=True)
class SlipOnset:
    """Where a contact first slips along the ramp from rest (see :func:`slip_onset`).

    Attributes:
        load_factor: lambda [-] at which a contact first reaches |f_t| = mu f_n (the couples
            and loads are lambda times the given ones); None when nothing slips by lambda = 1
            (or the ramp failed: see ``converged``).
        contact: that contact (a :class:`Contact`, sticking on the cone's edge), or None.
        contact_index: its index in ``solution.contacts``, or None.
        solution: the :class:`RodSolution` at the onset (its couples and loads scaled by
            ``load_factor``), or at lambda = 1 when nothing slips.
        converged: False where the ramp or a trial failed; ``message`` says how.
        message: how the search ended.
    """

    load_factor: float | None
    contact: Contact | None
    contact_index: int | None
    solution: RodSolution
    converged: bool = True
    message: str = ""


def slip_onset(
    lengths,
    EI,
    couples,
    obstacles,
    friction,
    loads=(),
    steps: int = 20,
    rtol: float = 1e-7,
    method: str = "taylor",
    n_samples: int = 2001,
) -> SlipOnset:
    """The load factor at which a contact first slips along the ramp from rest.

    The couples and loads are scaled by lambda from 0 to 1 (lengths fixed) in ``steps`` equal
    steps, each from the previous equilibrium (as :func:`exact_rod` does with friction and no
    ``previous``). Between the last all-stick step and the first step in which a contact slips,
    the onset is the root of max over the contacts of |f_t| - mu f_n, each trial solved from
    the last all-stick equilibrium with every contact held sticking; the root is bracketed and
    found by Brent's method (bisection safeguarding inverse interpolation) to ``rtol`` in
    lambda.

    Args:
        lengths, EI, couples, obstacles, loads, method, n_samples: as for :func:`exact_rod`.
        friction: mu >= 0 [-], a number or one per obstacle; some mu must be > 0.
        steps: the number of equal steps of the ramp (>= 1).
        rtol: the relative accuracy of the onset's lambda, in (0, 0.1].

    Returns:
        A :class:`SlipOnset`.

    Raises:
        ValueError: for bad rod input (as :func:`exact_rod`), friction 0 on every obstacle,
            bad ``steps`` or ``rtol``.
    """
    rod = _make_rod(lengths, EI, couples, obstacles, loads)
    check_method(method)
    n_samples = check_samples(n_samples)
    steps = check_steps(steps)
    mu = friction_array(friction, rod.radii.size)
    n_check = max(n_samples, 2001)
    if not np.any(mu > 0):
        raise ValueError("slip_onset needs friction > 0 on some obstacle")
    try:
        rtol = float(rtol)
    except (TypeError, ValueError) as err:
        raise ValueError(f"rtol must be a number in (0, 0.1], got {rtol!r}") from err
    if not (np.isfinite(rtol) and 0.0 < rtol <= 0.1):
        raise ValueError(f"rtol must be in (0, 0.1], got {rtol!r}")
    rest = _rest(rod)

    def slips(out):
        return any(c["fr"]["mode"] == "slip" and c["fr"]["mu"] > 0 for c in out[2])

    def result(lam, out, index=None, ok=True, msg=""):
        r = _interpolate(rest, rod, lam, [0])
        sol = _solution(r, out, method, n_samples, n_check, mu)
        contact = None if index is None else sol.contacts[index]
        ok = ok and sol.converged
        return SlipOnset(lam if index is not None else None, contact, index, sol, ok, msg)

    lam0, before = 0.0, (True, 0.0, [], math.nan, "")
    try:
        out, lam, lam0, before = _ramp(rod, mu, steps, method, n_check, stop=slips)
        if not out[0]:
            return result(lam0, (True, *before[1:]), ok=False, msg=out[4])
        if not slips(out):
            return result(1.0, out, msg="no contact slips by load factor 1")

        start = _interpolate(rest, rod, lam0, [0])
        cache = {}

        def excess(x):
            """max over the sticking contacts of (|f_t| - mu f_n), in units of EI / L^2."""
            o = _step(
                start,
                _interpolate(rest, rod, x, [0]),
                before[1],
                before[2],
                mu,
                method,
                n_check,
                allow_slip=False,
            )
            if not o[0]:
                raise _Failed(o)
            scale = rod.ei_ref / rod.length**2
            worst, index = -math.inf, None
            for i, c in enumerate(sorted(o[2], key=lambda c: c["s"])):
                if c["fr"]["mu"] > 0:
                    e = (abs(c["ft"]) - c["fr"]["mu"] * c["f"]) / scale
                    if e > worst:
                        worst, index = e, i
            cache[x] = (o, index)
            return worst if index is not None else -1.0

        lo, hi = lam0, lam
        if excess(hi) <= 0.0:  # slips though no held contact leaves the cone: bisect on it
            while hi - lo > rtol * hi / 4:
                mid = 0.5 * (lo + hi)
                trial = _step(
                    start,
                    _interpolate(rest, rod, mid, [0]),
                    before[1],
                    before[2],
                    mu,
                    method,
                    n_check,
                )
                if not trial[0]:
                    raise _Failed(trial)
                lo, hi = (lo, mid) if slips(trial) else (mid, hi)
            excess(lo)
            root = lo
        else:
            from scipy.optimize import brentq

            f_lo = excess(lo) if lo > 0 else -1.0
            if f_lo >= 0.0:
                root = lo
            else:
                root = brentq(
                    excess, lo, hi, xtol=rtol * max(lo, 1e-3 * hi) / 4, rtol=4 * np.finfo(float).eps
                )
                if root not in cache:
                    excess(root)
        o, index = cache[root]
        return result(root, o, index, msg="converged")
    except _Failed as err:
        return result(lam0, (True, *before[1:]), ok=False, msg=f"a trial failed: {err.out[4]}")
    except _OutOfShots:
        return result(lam0, (True, *before[1:]), ok=False, msg="a trial ran out of shots")

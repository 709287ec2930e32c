"""Independent reference solutions for checking the model (model.md §7, §8, §11). Needs SciPy.

These do not use the Smooth Curvature Model: the elastica is integrated by shooting with
SciPy's DOP853, so comparing against it tests the model, not the code against itself.

The exact rod
-------------
:func:`exact_rod` is the equilibrium of an inextensible planar Kirchhoff rod (model.md §11),
written in plain NumPy/SciPy and sharing no code with the model:

* clamped at the origin, heading +x; arc length s in [0, L], L = sum of the module lengths;
* modules base to tip, module j of length L_j with a constant bending stiffness EI_j;
* module j's actuator couple M_a,j acts between its base and its tip plate (model.md §8:
  actuators are internal to their module), so it adds a constant bending moment M_a,j over
  module j's span only, and the moment at the tip is the last module's couple;
* dead point loads [Fx, Fy] at given arc positions;
* frictionless contact with circular obstacles, with complementarity: at a contact the gap is
  0, the rod is tangent to the circle (or, at the free end, merely touches it), and the force
  acts along the obstacle's outward normal with a magnitude >= 0; elsewhere there is no
  force and the gap is >= 0.

With the bending moment m(s) = M_a(s) + m_F(s), where M_a(s) is the couple of the module
that holds s, the state obeys

    theta' = m / EI,   (x, y)' = (cos theta, sin theta),   m_F' = -(t x N(s)),

where N(s) is the sum of the external forces distal to s (piecewise constant: it jumps at
the loads and contacts) and t = (cos theta, sin theta). The end condition is m_F(L) = 0,
i.e. m(L) equals the last module's couple. So m_F(s) = sum over the distal forces of
(p_i - p(s)) x F_i: a positive couple bends the rod counter-clockwise, like alpha_1 > 0.

**Shooting.** The unknowns are the base moment and, for each contact, its arc position s_c,
the polar angle psi of the contact point on the circle and the force magnitude f (the force
is f (cos psi, sin psi)). The conditions are m_F(L) = 0, p(s_c) = centre + r (cos psi,
sin psi) (gap = 0 and the force along the outward normal) and t(s_c) . (cos psi, sin psi) = 0
(tangency); a contact at the free end drops s_c and tangency. They are solved in units of L,
EI/L and EI/L^2, to a residual below 1e-11 (typically 1e-15): first by a quasi-Newton method
of our own (a differenced Jacobian, Broyden's updates, only steps that decrease the residual),
which converges from a warm start or a continuation step; where it does not, by
``scipy.optimize.root`` (MINPACK hybrd) from the same start, falling back to
Levenberg-Marquardt. A warm check of a plan thus never imports ``scipy.optimize``.

Between the point forces (and inside one module) N, EI and M_a are constant, so the rod is
an elastica there. Each such piece is integrated with an adaptive Taylor series of order 28
(its coefficients from the exact recurrences for sin and cos of a series), which gives the
state to ~1e-15 in a few steps and serves the dense output; ``method="dop853"`` integrates
the same pieces with SciPy's DOP853 (rtol 1e-12) instead, as a cross-check.

**Contacts** are found with a primal active set: the contact-free rod first (loads ramped in
from zero by continuation, so the natural branch is followed), then repeatedly: move a
contact that slid past the free end onto the end, drop the contact whose force pulls most
(f < 0), else add a contact (f = 0) at the deepest penetration of the rod into an obstacle,
and re-solve, until no penetration and no pulling force is left. Should a new contact not
converge, the penetrated obstacles are grown from radii at which the rod just clears them
to their full radii, solving as they grow; as a last resort loads, couples and contacts are
ramped together from zero. Non-penetration is checked at the end on a dense sampling (at
least 2001 points) with each local gap minimum refined by resampling to 1e-13 L:
``RodSolution.min_gap`` reports it, and ``converged`` requires it >= -1e-9 L.

**Limits.** Contacts are points. A rod bent more tightly than an obstacle it lies on (its
curvature above 1/r there) wraps onto it with a distributed contact, which this does not
model; nor is there a way out for a rod threaded between overlapping obstacles. Such cases
end with ``converged=False`` after a bounded number of shots.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

# model.md §7 (Bisshopp & Drucker 1945): alpha = P L^2 / EI -> (dx/L, dy/L, tip angle [deg])
ELASTICA_TABLE = {
    0.5: (0.01592, 0.16214, 14.011),
    1.0: (0.05643, 0.30172, 26.434),
    2.0: (0.16064, 0.49346, 44.791),
    3.0: (0.25442, 0.60325, 56.495),
    5.0: (0.38763, 0.71379, 69.635),
    10.0: (0.55500, 0.81061, 81.949),
}


def _scipy():
    try:
        from scipy.integrate import solve_ivp
        from scipy.optimize import brentq
    except ImportError as err:  # pragma: no cover - scipy is in the [dev] extra
        raise ImportError("smoothcurve.reference needs SciPy: pip install scipy") from err
    return solve_ivp, brentq


def _shoot(alpha: float, kappa0: float):
    solve_ivp, _ = _scipy()

    # theta: the downward tangent angle; EI theta'' = -P cos theta on s in [0, 1] (scaled by L)
    def rhs(s, y):
        theta, dtheta, x, ydown = y
        return [dtheta, -alpha * np.cos(theta), np.cos(theta), np.sin(theta)]

    sol = solve_ivp(
        rhs, (0.0, 1.0), [0.0, kappa0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14
    )
    return sol.y[:, -1]


@functools.cache
def elastica_tip(alpha: float) -> tuple[float, float, float]:
    """Exact tip of an inextensible cantilever (L = 1) under a dead tip load pointing down.

    Args:
        alpha: the load P L^2 / EI (dimensionless), >= 0.

    Returns:
        (x, y, heading): tip position as a fraction of L and tip heading [rad], in the model's
        frame (base at the origin along +x), so y < 0 and heading < 0 for alpha > 0.
    """
    _, brentq = _scipy()
    alpha = float(alpha)
    if not np.isfinite(alpha) or alpha < 0:
        raise ValueError(f"alpha = P L^2 / EI must be finite and >= 0, got {alpha!r}")
    if alpha == 0.0:
        return 1.0, 0.0, 0.0
    kappa0 = brentq(lambda k: _shoot(alpha, k)[1], 0.0, alpha + 1e-9, xtol=1e-15, rtol=1e-15)
    theta, _, x, ydown = _shoot(alpha, kappa0)
    return float(x), float(-ydown), float(-theta)


# --------------------------------------------------------------------------------------------
# The exact rod (model.md §11)
# --------------------------------------------------------------------------------------------


class Contact(NamedTuple):
    """One contact of the exact rod; ``contact[:3]`` is ``(s, force, obstacle)``.

    Attributes:
        s: arc position of the contact from the base [m].
        force: magnitude of the contact force [N], >= 0 at a solution; the force on the rod is
            ``force * normal``.
        obstacle: index of the obstacle in the ``obstacles`` argument.
        point: the contact point on the rod [m], shape (2,).
        heading: the rod's heading at the contact [rad].
        normal: the obstacle's outward unit normal at ``point``, shape (2,).
        at_tip: True for a contact at the rod's free end (no tangency required there).
    """

    s: float
    force: float
    obstacle: int
    point: np.ndarray
    heading: float
    normal: np.ndarray
    at_tip: bool


@dataclass(frozen=True)
class RodSolution:
    """Equilibrium of the exact rod (see :func:`exact_rod`).

    Attributes:
        s: arc positions of the samples [m], uniform on [0, L_total], shape (n,).
        points: backbone positions at ``s`` [m], shape (n, 2).
        heading: tangent angle at ``s`` [rad], 0 at the base, unwrapped.
        moment: bending moment m(s) [N m], counter-clockwise positive (curvature = m / EI);
            at a module joint the sample takes the distal module's value.
        tip_pose: ``[x, y, heading]`` of the tip [m, m, rad].
        base_moment: the bending moment at the clamp m(0) [N m] (the first module's couple
            included).
        contacts: the active contacts, base to tip (:class:`Contact`).
        min_gap: the smallest gap between the rod and any obstacle [m], from a dense sampling
            with refined local minima; +inf without obstacles. Negative means penetration.
        residual: largest shooting residual (dimensionless: the end moment in units of
            EI_max / L_total, positions in units of L_total, tangency as a cosine).
        converged: True when the shooting converged, no contact pulls (force >= 0) and the rod
            does not penetrate (min_gap >= -1e-9 L_total).
        message: how the solve ended.
    """

    s: np.ndarray
    points: np.ndarray
    heading: np.ndarray
    moment: np.ndarray
    tip_pose: np.ndarray
    base_moment: float
    contacts: list
    min_gap: float
    residual: float
    converged: bool
    message: str = ""


_ORDER = 28  # Taylor order of the piece integrator
_TAIL = 1e-17  # size of the last Taylor terms at the chosen step (radians)
_PEN_TOL = 1e-11  # penetration that triggers a new contact, a fraction of L_total
_F_TOL = 1e-10  # pulling force that drops a contact, in units of EI_max / L_total^2
_RES_TOL = 1e-11  # accepted shooting residual (dimensionless)
_MAX_SHOTS = 6000  # shots (integrations of the whole rod) one call may spend
_FD_STEP = 1.5e-8  # Newton's forward-difference step, relative (about sqrt of float64's eps)


class _OutOfShots(Exception):
    pass


@dataclass(frozen=True)
class _Rod:
    bounds: np.ndarray  # (M + 1,) module boundaries [m]
    EI: np.ndarray  # (M,)
    couples: np.ndarray  # (M,)
    load_s: np.ndarray  # (K,)
    load_F: np.ndarray  # (K, 2)
    centres: np.ndarray  # (O, 2)
    radii: np.ndarray  # (O,)
    shots: list = field(default_factory=lambda: [0], compare=False)  # a mutable counter

    @property
    def length(self) -> float:
        return float(self.bounds[-1])

    @property
    def ei_ref(self) -> float:
        return float(self.EI.max())


def _module_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name} must be a number or a sequence of numbers, got {value!r}"
        ) from err
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D sequence, got shape {arr.shape}")
    if arr.ndim == 1 and arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _make_rod(lengths, EI, couples, obstacles, loads) -> _Rod:
    arrs = {
        "lengths": _module_array(lengths, "lengths"),
        "EI": _module_array(EI, "EI"),
        "couples": _module_array(couples, "couples"),
    }
    sizes = {a.size for a in arrs.values() if a.ndim == 1}
    if len(sizes) > 1:
        shapes = {k: a.shape for k, a in arrs.items()}
        raise ValueError(f"lengths, EI and couples need one entry per module, got {shapes}")
    n_mod = sizes.pop() if sizes else 1
    L, ei, cpl = (np.broadcast_to(arrs[k], (n_mod,)).astype(float) for k in arrs)
    if np.any(L <= 0):
        raise ValueError(f"module lengths must be > 0 [m], got {L.tolist()}")
    if np.any(ei <= 0):
        raise ValueError(f"bending stiffnesses EI must be > 0 [N m^2], got {ei.tolist()}")
    bounds = np.concatenate([[0.0], np.cumsum(L)])
    total = float(bounds[-1])

    centres, radii = [], []
    for k, ob in enumerate(obstacles):
        try:
            centre, radius = ob
            centre = np.asarray(centre, dtype=float)
            radius = float(radius)
        except (TypeError, ValueError) as err:
            raise ValueError(f"obstacle {k} must be (centre (2,), radius), got {ob!r}") from err
        if centre.shape != (2,):
            raise ValueError(f"obstacle {k}: centre must have shape (2,), got {centre.shape}")
        if not (np.all(np.isfinite(centre)) and np.isfinite(radius)):
            raise ValueError(f"obstacle {k}: centre and radius must be finite, got {ob!r}")
        if radius <= 0:
            raise ValueError(f"obstacle {k}: radius must be > 0 [m], got {radius}")
        if np.hypot(*centre) - radius <= 0:
            raise ValueError(f"obstacle {k} contains (or touches) the clamped base at the origin")
        centres.append(centre)
        radii.append(radius)

    load_s, load_F = [], []
    for k, ld in enumerate(loads):
        try:
            s, force = ld
            s = float(s)
            force = np.asarray(force, dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError(f"load {k} must be (s, [Fx, Fy]), got {ld!r}") from err
        if force.shape != (2,):
            raise ValueError(f"load {k}: force must have shape (2,), got {force.shape}")
        if not (np.isfinite(s) and np.all(np.isfinite(force))):
            raise ValueError(f"load {k}: s and force must be finite, got {ld!r}")
        if not 0.0 <= s <= total:
            raise ValueError(f"load {k}: s = {s} must lie on the rod, in [0, {total}] m")
        load_s.append(s)
        load_F.append(force)

    return _Rod(
        bounds=bounds,
        EI=ei,
        couples=cpl,
        load_s=np.asarray(load_s, dtype=float),
        load_F=np.asarray(load_F, dtype=float).reshape(-1, 2),
        centres=np.asarray(centres, dtype=float).reshape(-1, 2),
        radii=np.asarray(radii, dtype=float),
    )


# ---- integration of one piece: constant N, EI and couple ------------------------------------


def _taylor_coeffs(th, mf, x, y, a, b, nx, ny):
    """Taylor coefficients of (theta, m_F, x, y) for theta' = a + b m_F, m_F' = nx sin - ny cos."""
    T, Mf, X, Y = [th], [mf], [x], [y]
    S, C, D = [math.sin(th)], [math.cos(th)], []
    for k in range(_ORDER):
        k1 = k + 1
        t = (b * Mf[k] + (a if k == 0 else 0.0)) / k1
        T.append(t)
        D.append(k1 * t)
        Mf.append((nx * S[k] - ny * C[k]) / k1)
        X.append(C[k] / k1)
        Y.append(S[k] / k1)
        s_ = c_ = 0.0
        for j in range(k1):
            d = D[j]
            s_ += d * C[k - j]
            c_ -= d * S[k - j]
        S.append(s_ / k1)
        C.append(c_ / k1)
    # step: the last terms of theta, sin theta and cos theta below _TAIL
    h = math.inf
    for k in (_ORDER - 2, _ORDER - 1, _ORDER):
        ck = max(abs(T[k]), abs(S[k]), abs(C[k]))
        if ck > 0:
            h = min(h, (_TAIL / ck) ** (1.0 / k))
    return (T, Mf, X, Y), h


def _horner(c, u):
    v = 0.0
    for ck in reversed(c):
        v = v * u + ck
    return v


def _piece_taylor(state, s0, s1, a, b, nx, ny, dense):
    th, mf, x, y = state
    s = s0
    steps = []
    for _ in range(100000):
        if s >= s1:
            break
        coeffs, h = _taylor_coeffs(th, mf, x, y, a, b, nx, ny)
        last = s + h >= s1 or h >= (s1 - s) * (1 - 1e-14)
        if last:
            h = s1 - s
        th, mf, x, y = (_horner(c, h) for c in coeffs)
        if dense:
            steps.append((s, s + h, coeffs))
        s = s1 if last else s + h
    else:  # pragma: no cover - the step never collapses for finite data
        raise RuntimeError("Taylor integration did not finish")
    return (th, mf, x, y), steps


def _piece_dop853(state, s0, s1, a, b, nx, ny, dense):
    solve_ivp, _ = _scipy()

    def rhs(_s, z):
        th, mf = z[0], z[1]
        c, s = math.cos(th), math.sin(th)
        return [a + b * mf, nx * s - ny * c, c, s]

    atol = [1e-14, 1e-14 * max(abs(state[1]), 1.0), 1e-14, 1e-14]
    sol = solve_ivp(
        rhs, (s0, s1), list(state), method="DOP853", rtol=1e-12, atol=atol, dense_output=dense
    )
    end = tuple(float(v) for v in sol.y[:, -1])
    return end, ([(s0, s1, sol.sol)] if dense else [])


def _forces(rod: _Rod, lam: float, contacts):
    """(s, F) of the loads (scaled by lam) and of the contacts (from their unknowns)."""
    out = [(float(s), lam * F) for s, F in zip(rod.load_s, rod.load_F, strict=True)]
    for c in contacts:
        u = np.array([math.cos(c["psi"]), math.sin(c["psi"])])
        out.append((rod.length if c["at_tip"] else c["s"], c["f"] * u))
    return out


def _integrate(rod: _Rod, lam: float, mf0: float, forces, method: str, dense: bool = False):
    """Shoot from the base. Returns (states at the cut points, m_F at the end, dense pieces).

    Beyond L the rod is continued as a rigid straight lever (EI = inf, no couple), so that a
    contact whose arc position the solver moves past the end still gives smooth residuals.
    """
    L = rod.length
    piece = _piece_taylor if method == "taylor" else _piece_dop853
    s_end = max([L] + [s for s, _ in forces])
    cuts = {float(v) for v in rod.bounds[1:]} | {s_end} | {s for s, _ in forces if s > 0}
    cuts = sorted(cuts)
    state = (0.0, float(mf0), 0.0, 0.0)
    at = {0.0: state}
    pieces = []
    a = 0.0
    n_mod = rod.EI.size
    for b in cuts:
        if b <= a:
            continue
        N = np.zeros(2)
        for s, F in forces:
            if s >= b:
                N = N + F
        if a < L:
            j = min(int(np.searchsorted(rod.bounds, a, side="right")) - 1, n_mod - 1)
            inv_ei = 1.0 / rod.EI[j]
            kap = lam * rod.couples[j] * inv_ei
            couple = lam * rod.couples[j]
        else:
            inv_ei = kap = couple = 0.0
        state, steps = piece(state, a, b, kap, inv_ei, float(N[0]), float(N[1]), dense)
        at[b] = state
        if dense and a < L:
            pieces.append((a, b, couple, method, steps))
        a = b
    return at, state[1], pieces


def _state_at(at, s):
    if s <= 0:
        return (0.0, 0.0, s, 0.0)  # the clamp's rigid continuation before the base
    return at[s]


# ---- the shooting equations -------------------------------------------------------------


def _unpack(rod: _Rod, z, spec):
    lt, ei = rod.length, rod.ei_ref
    mf0 = z[0] * ei / lt
    contacts, i = [], 1
    for k, at_tip in spec:
        if at_tip:
            psi, f = z[i], z[i + 1]
            s, i = lt, i + 2
        else:
            s, psi, f = z[i] * lt, z[i + 1], z[i + 2]
            i += 3
        contacts.append({"obstacle": k, "at_tip": at_tip, "s": s, "psi": psi, "f": f * ei / lt**2})
    return mf0, contacts


def _pack(rod: _Rod, mf0, contacts):
    lt, ei = rod.length, rod.ei_ref
    z = [mf0 * lt / ei]
    for c in contacts:
        psi = math.remainder(c["psi"], 2 * math.pi)
        if not c["at_tip"]:
            z.append(c["s"] / lt)
        z += [psi, c["f"] * lt**2 / ei]
    return np.asarray(z, dtype=float)


def _residual(z, rod: _Rod, lam, spec, method):
    lt, ei = rod.length, rod.ei_ref
    rod.shots[0] += 1
    if rod.shots[0] > _MAX_SHOTS:
        raise _OutOfShots
    mf0, contacts = _unpack(rod, z, spec)
    at, mf_end, _ = _integrate(rod, lam, mf0, _forces(rod, lam, contacts), method)
    res = [mf_end * lt / ei]
    for c in contacts:
        th, _, x, y = _state_at(at, c["s"])
        k = c["obstacle"]
        u = (math.cos(c["psi"]), math.sin(c["psi"]))
        res.append((x - rod.centres[k, 0] - rod.radii[k] * u[0]) / lt)
        res.append((y - rod.centres[k, 1] - rod.radii[k] * u[1]) / lt)
        if not c["at_tip"]:
            res.append(math.cos(th) * u[0] + math.sin(th) * u[1])
    return np.asarray(res)


def _jacobian_fd(fun, z, F):
    """Forward-difference Jacobian of ``fun`` at ``z`` (where it is ``F``)."""
    h = _FD_STEP * np.maximum(np.abs(z), 1.0)
    J = np.empty((F.size, z.size))
    for i in range(z.size):
        zi = z.copy()
        zi[i] += h[i]
        J[:, i] = (fun(zi) - F) / h[i]
    return J


def _newton(fun, z0, tol: float, F0=None, max_iter: int = 12, max_jacobians: int = 3):
    """Quasi-Newton for the small shooting systems, from a start near the solution (a warm
    start, a continuation step): a forward-difference Jacobian, Broyden's rank-one update of it
    after each step, and least-squares steps, each taken only where it decreases |F|. Where an
    updated Jacobian's step does not, the Jacobian is differenced again. Returns (z, max |F(z)|)
    of the last (best) point. ``F0`` is ``fun(z0)`` where the caller has it already.

    It is the fast path, not the robust one: it stops at max |F| <= tol, after ``max_iter``
    steps or ``max_jacobians`` differenced Jacobians, or where a fresh Jacobian's step does not
    decrease |F| (the floor of rounding, or a start too far to converge from without a
    globalization). :func:`_root` then accepts the point or hands on to SciPy's MINPACK, whose
    trust region converges from farther (and whose import a one-off CLI run thus skips).
    """
    z = np.asarray(z0, dtype=float)
    F = fun(z) if F0 is None else F0
    if not np.all(np.isfinite(F)):
        return z, math.inf
    f2, J, fresh, jacobians = float(F @ F), None, False, 0
    for _ in range(max_iter):
        if np.max(np.abs(F)) <= tol:
            break
        if J is None:
            if jacobians == max_jacobians:
                break
            J, fresh, jacobians = _jacobian_fd(fun, z, F), True, jacobians + 1
            if not np.all(np.isfinite(J)):
                break
        z_new = z + np.linalg.lstsq(J, -F, rcond=None)[0]
        F_new = fun(z_new)
        f2_new = float(F_new @ F_new)
        if not (np.isfinite(f2_new) and f2_new < f2):
            if fresh:
                break  # a fresh Newton step does not decrease |F|: not converging from here
            J = None  # the updated Jacobian misleads: difference it again
            continue
        step = z_new - z
        J = J + np.outer(F_new - F - J @ step, step) / (step @ step)
        z, F, f2, fresh = z_new, F_new, f2_new, False
    return z, float(np.max(np.abs(F)))


def _root(rod: _Rod, lam, mf0, contacts, method):
    """Solve the shooting equations for a fixed contact set. Returns (ok, mf0, contacts, res).

    Newton's method first (:func:`_newton`); where it does not reach the tolerance, SciPy's
    MINPACK hybrd from the same start and then Levenberg-Marquardt from the best point."""
    spec = [(c["obstacle"], c["at_tip"]) for c in contacts]
    z0 = _pack(rod, mf0, contacts)

    def fun(z):
        return _residual(z, rod, lam, spec, method)

    F0 = fun(z0)
    best_z, best_r = z0, np.max(np.abs(F0))
    if best_r > _RES_TOL * 1e-2:
        z, r = _newton(fun, z0, _RES_TOL * 1e-3, F0)
        if np.isfinite(r) and r < best_r:
            best_z, best_r = z, r
    if best_r > _RES_TOL:
        from scipy.optimize import least_squares, root

        sol = root(fun, z0, method="hybr", options={"xtol": 1e-14, "maxfev": 100 * (z0.size + 1)})
        r = np.max(np.abs(sol.fun))  # MINPACK's residual at sol.x: no shot again
        if np.isfinite(r) and r < best_r:
            best_z, best_r = sol.x, r
        if best_r > _RES_TOL:
            ls = least_squares(
                fun,
                best_z,
                method="lm",
                xtol=1e-15,
                ftol=1e-15,
                gtol=1e-15,
                max_nfev=10 * (z0.size + 1),
            )
            r = np.max(np.abs(ls.fun))
            if np.isfinite(r) and r < best_r:
                best_z, best_r = ls.x, r
    mf0, contacts = _unpack(rod, best_z, spec)
    return best_r <= _RES_TOL, mf0, contacts, float(best_r)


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
        cx, cy = rod.centres[k]
        r = rod.radii[k]

        def gap(v, cx=cx, cy=cy, r=r):
            _, _, px, py = dense(v)
            return np.hypot(px - cx, py - cy) - r

        g = np.hypot(x - cx, y - cy) - r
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
            psi = math.atan2(py[0] - rod.centres[k, 1], px[0] - rod.centres[k, 0])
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
        radii = rod.radii.copy()
        for k, d in depths.items():
            radii[k] = max(radii[k] - (1 - tau) * (d + _PEN_TOL * lt), 0.05 * radii[k])
        return replace(rod, radii=radii, shots=rod.shots)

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
            rel = np.asarray(c.point) - rod.centres[c.obstacle]
            start.append(
                {
                    "obstacle": int(c.obstacle),
                    "at_tip": bool(c.at_tip),
                    "s": float(min(c.s, lt)),
                    "psi": math.atan2(rel[1], rel[0]),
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


def exact_rod(
    lengths,
    EI,
    couples,
    obstacles=(),
    loads=(),
    n_samples: int = 2001,
    guess: RodSolution | None = None,
    method: str = "taylor",
) -> RodSolution:
    """Equilibrium of the exact inextensible Kirchhoff rod with frictionless contact (§11).

    The rod is clamped at the origin heading +x. See the module docstring for the model and
    the method.

    Args:
        lengths: module lengths L_j [m], base to tip: a number (one module) or a sequence.
        EI: bending stiffness EI_j [N m^2] of each module (a number applies to all modules).
        couples: actuator couple M_a,j [N m] of each module, acting within that module
            (between its base and its tip plate); positive bends counter-clockwise (+y).
        obstacles: circles, a sequence of ``(centre (2,) [m], radius [m])``. None may contain
            or touch the base.
        loads: dead point loads, a sequence of ``(s [m] from the base, [Fx, Fy] [N])``.
        n_samples: number of uniform samples of the returned shape (>= 2).
        guess: a previous :class:`RodSolution` to start from (its base moment and contacts),
            e.g. for a nearby problem; without it the solve starts from the contact-free rod.
        method: ``"taylor"`` (default) or ``"dop853"``: the integrator of the pieces of
            constant internal force (see the module docstring).

    Returns:
        A :class:`RodSolution`. Check ``converged``: False means the shooting or the active
        set failed, or that the result pulls or penetrates.

    Raises:
        ValueError: for non-positive or non-finite lengths or EI, non-finite couples, loads
            off the rod, malformed obstacles or loads, an obstacle that contains the base,
            n_samples < 2 or an unknown method.
    """
    rod = _make_rod(lengths, EI, couples, obstacles, loads)
    if method not in ("taylor", "dop853"):
        raise ValueError(f"method must be 'taylor' or 'dop853', got {method!r}")
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    n_samples = int(n_samples)
    n_check = max(n_samples, 2001)
    lt = rod.length

    if guess is not None and not isinstance(guess, RodSolution):
        raise ValueError(f"guess must be a RodSolution or None, got {type(guess).__name__}")
    try:
        ok, mf0, contacts, res, msg = _solve(rod, guess, method, n_check)
    except _OutOfShots:
        ok, mf0, contacts, res = False, 0.0, [], math.nan
        msg = f"gave up after {_MAX_SHOTS} shots (the contact-free shape is returned)"
        if rod.load_F.size:
            rod.shots[0] = 0
            try:
                _, mf0, _ = _free_solution(rod, method)
            except _OutOfShots:  # pragma: no cover
                mf0 = 0.0

    forces = _forces(rod, 1.0, contacts)
    at, _, pieces = _integrate(rod, 1.0, mf0, forces, method, dense=True)
    dense = _Dense(pieces, lt)
    s = np.linspace(0.0, lt, n_samples)
    th, m, x, y = dense(s)
    th_l, _, x_l, y_l = at[lt]
    out_contacts = []
    for c in sorted(contacts, key=lambda c: c["s"]):
        k = c["obstacle"]
        thc, _, xc, yc = _state_at(at, c["s"])
        p = np.array([xc, yc])
        rel = p - rod.centres[k]
        out_contacts.append(
            Contact(
                float(c["s"]),
                float(c["f"]),
                int(k),
                p,
                float(thc),
                rel / np.hypot(*rel),
                bool(c["at_tip"]),
            )
        )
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
    )

"""The exact rod of model.md §11, its data and its shooting: the rod and its solution
(:class:`Contact`, :class:`RodSolution`), the integrators of one piece of constant internal
force (Taylor series, DOP853), the shot from the base, and the shooting equations with their
root finders (our quasi-Newton, then SciPy's MINPACK). The method is described in
:mod:`smoothcurve.reference`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .elastica import _scipy
from .obstacles import (
    _obstacle,
    _surface,
    _surface_distance,
)

# --------------------------------------------------------------------------------------------
# The exact rod (model.md §11)
# --------------------------------------------------------------------------------------------


class Contact(NamedTuple):
    """One contact of the exact rod; ``contact[:3]`` is ``(s, force, obstacle)``.

    Attributes:
        s: arc position of the contact from the base [m].
        force: magnitude f_n of the normal contact force [N], >= 0 at a solution; the force on
            the rod is ``force * normal + friction_force * tangent``.
        obstacle: index of the obstacle in the ``obstacles`` argument.
        point: the contact point on the rod [m], shape (2,).
        heading: the rod's heading at the contact [rad].
        normal: the obstacle's outward unit normal at ``point``, shape (2,).
        at_tip: True for a contact at the rod's free end (no tangency required there).
        friction_force: the tangential force f_t [N] along ``tangent``; |f_t| <= mu f_n, and
            f_t > 0 pushes the rod towards its tip. 0 without friction.
        state: ``"stick"`` (no slip over the load step) or ``"slip"`` (f_t = -mu f_n sign(slip));
            a frictionless contact reports ``"slip"``.
        tangent: the obstacle's unit tangent t_obs at ``point``, oriented so that
            ``t_obs . t_rod > 0`` (t_rod the rod's tangent), shape (2,).
        surface: the contact point's coordinate u along the obstacle's surface [m], positive
            along ``tangent`` (a circle of radius r: r times the polar angle in (-pi, pi],
            signed by the tangent's sense; a half-plane: ``tangent . (point - its point)``).
        arc_fraction: sigma = s / L_total of the contact (1 at the tip) [-].
        slip: the slip delta = Delta u - L_bar Delta sigma over the load step [m], measured from
            ``anchor``; 0 for a sticking contact and without friction.
        anchor: ``(u_0 [m], sigma_0 [-])``, where the step's slip is measured from: the previous
            equilibrium's contact point, or the touchdown point of a contact new in the step;
            None without friction.
    """

    s: float
    force: float
    obstacle: int
    point: np.ndarray
    heading: float
    normal: np.ndarray
    at_tip: bool
    friction_force: float = 0.0
    state: str = "slip"
    tangent: np.ndarray | None = None
    surface: float = math.nan
    arc_fraction: float = math.nan
    slip: float = 0.0
    anchor: tuple | None = None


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
        lengths: the module lengths it was solved for [m], shape (M,).
        EI: the modules' bending stiffnesses [N m^2], shape (M,).
        couples: the modules' actuator couples it was solved for [N m], shape (M,).
        loads: the dead loads it was solved for, a tuple of ``(s [m], [Fx, Fy] [N])``.
        friction: the friction coefficient mu [-] of each obstacle, shape (O,).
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
    lengths: np.ndarray | None = None
    EI: np.ndarray | None = None
    couples: np.ndarray | None = None
    loads: tuple = ()
    friction: np.ndarray | None = None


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
    centres: np.ndarray  # (O, 2): a circle's centre, a half-plane's point [m]
    radii: np.ndarray  # (O,): a circle's radius [m], 0 for a half-plane
    kinds: tuple = ()  # (O,): "circle" or "halfplane"
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (O, 2) half-planes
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

    centres, radii, kinds, normals = [], [], [], []
    for k, ob in enumerate(obstacles):
        kind, a, b = _obstacle(ob, k)
        if kind == "circle":
            if np.hypot(*a) - b <= 0:
                raise ValueError(
                    f"obstacle {k} contains (or touches) the clamped base at the origin"
                )
            centres.append(a)
            radii.append(b)
            normals.append(np.full(2, np.nan))
        else:
            if float(b @ (np.zeros(2) - a)) <= 0:
                raise ValueError(
                    f"obstacle {k} (a half-plane) contains (or touches) the clamped base at "
                    "the origin"
                )
            centres.append(a)
            radii.append(0.0)
            normals.append(b)
        kinds.append(kind)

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
        kinds=tuple(kinds),
        normals=np.asarray(normals, dtype=float).reshape(-1, 2),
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
    """(s, F) of the loads (scaled by lam) and of the contacts (from their unknowns): f_n along
    the outward normal and, for a contact with friction, f_t along t_obs."""
    out = [(float(s), lam * F) for s, F in zip(rod.load_s, rod.load_F, strict=True)]
    for c in contacts:
        if rod.kinds[c["obstacle"]] == "circle":
            u = np.array([math.cos(c["psi"]), math.sin(c["psi"])])
            force = c["f"] * u
            tangent = (-u[1], u[0])
        else:
            _, normal, tangent = _surface(rod, c["obstacle"], c["psi"])
            force = c["f"] * np.asarray(normal)
        if "fr" in c:
            o = c["fr"]["orient"]
            force = force + c["ft"] * o * np.asarray(tangent)
        out.append((rod.length if c["at_tip"] else c["s"], force))
    return out


def _slip(rod: _Rod, c) -> float:
    """The slip delta = Delta u - L_bar Delta sigma [m] of a contact with friction since its
    anchor (a tip contact: delta = Delta u)."""
    fr = c["fr"]
    psi_a, sigma_a = fr["anchor"]
    du = fr["orient"] * _surface_distance(rod, c["obstacle"], c["psi"], psi_a)
    if c["at_tip"]:
        return du
    lbar = 0.5 * (fr["length"] + rod.length)
    return du - lbar * (c["s"] / rod.length - sigma_a)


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
    """Unknowns -> (m_F(0), contacts). A contact's ``spec`` entry is ``(obstacle, at_tip)``,
    or ``(obstacle, at_tip, fr)`` with friction: then f_t is an unknown too and ``fr`` (its
    law: mode, slip direction, mu, t_obs's sense, anchor) rides along in the contact."""
    lt, ei = rod.length, rod.ei_ref
    mf0 = z[0] * ei / lt
    contacts, i = [], 1
    for entry in spec:
        k, at_tip = entry[0], entry[1]
        scale = 1.0 if rod.kinds[k] == "circle" else lt
        if at_tip:
            psi, f = z[i] * scale, z[i + 1]
            s, i = lt, i + 2
        else:
            s, psi, f = z[i] * lt, z[i + 1] * scale, z[i + 2]
            i += 3
        c = {"obstacle": k, "at_tip": at_tip, "s": s, "psi": psi, "f": f * ei / lt**2}
        if len(entry) > 2:
            c["fr"], c["ft"] = entry[2], z[i] * ei / lt**2
            i += 1
        contacts.append(c)
    return mf0, contacts


def _pack(rod: _Rod, mf0, contacts):
    lt, ei = rod.length, rod.ei_ref
    z = [mf0 * lt / ei]
    for c in contacts:
        if rod.kinds[c["obstacle"]] == "circle":
            psi = math.remainder(c["psi"], 2 * math.pi)
        else:
            psi = c["psi"] / lt
        if not c["at_tip"]:
            z.append(c["s"] / lt)
        z += [psi, c["f"] * lt**2 / ei]
        if "fr" in c:
            z.append(c["ft"] * lt**2 / ei)
    return np.asarray(z, dtype=float)


def _spec(contacts):
    return [
        (c["obstacle"], c["at_tip"], c["fr"]) if "fr" in c else (c["obstacle"], c["at_tip"])
        for c in contacts
    ]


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
        if rod.kinds[k] == "circle":
            u = (math.cos(c["psi"]), math.sin(c["psi"]))
            res.append((x - rod.centres[k, 0] - rod.radii[k] * u[0]) / lt)
            res.append((y - rod.centres[k, 1] - rod.radii[k] * u[1]) / lt)
        else:
            q, u, _ = _surface(rod, k, c["psi"])
            res.append((x - q[0]) / lt)
            res.append((y - q[1]) / lt)
        if not c["at_tip"]:
            res.append(math.cos(th) * u[0] + math.sin(th) * u[1])
        if "fr" in c:
            fr = c["fr"]
            if fr["mode"] == "stick":  # no slip since the anchor
                res.append(_slip(rod, c) / lt)
            else:  # on the cone's edge, against the slip
                res.append((c["ft"] + fr["dir"] * fr["mu"] * c["f"]) * lt**2 / ei)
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
    spec = _spec(contacts)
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

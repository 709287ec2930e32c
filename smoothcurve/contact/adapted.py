"""The contact-adapted curvature: each module split at its contacts into pieces.

A concentrated contact force makes the bending moment's slope jump at the contact, so the exact
curvature has a kink there (model.md §11), which one Legendre polynomial over the whole module
meets only slowly (27 mm on the built-in example at n = 3). Here module j with contacts at arc
fractions c_1 < ... < c_K is split at them into K + 1 pieces, [0, c_1], ..., [c_K, 1]; each
piece has its own n_modes + 2 shifted-Legendre modes over its own arc (:func:`piece_modes`),
and the curvature is continuous at every break (only its slope jumps). Each contact sits
exactly on a break.

The pieces are the arm chain of :mod:`smoothcurve.model.chain` with piece lengths l_p = L_j (hi
- lo)
that move with the contacts: piece p of module j carries module j's EI and actuator couple M_a,j
(which does work on the module's total turn, the sum of its pieces' alpha_1), and the break
conditions are kappa_p(1) = kappa_{p+1}(0), imposed with a multiplier mu (a Galerkin solution
on the continuous-curvature subspace; mu -> 0 as modes are added).

Two solves use one compiled kernel (:func:`_solve_kernel`), a Gauss–Newton SQP on

    unknowns x = [u (2 M), c (K), f (K), alpha (P n), mu (K)]
    equalities: equilibrium + C^T mu, continuity, gap(c_i) = 0, tangency dg/ds(c_i) = 0
    objective:  the planner's weighted tip-pose error (plans) or none (statics)

- :func:`refine_plan` starts from a plan of the global model (whose curvature each piece
  represents exactly at the start) and moves forces, contacts and shape until the adapted
  model's tip is on the target, the least change that does it (a small proximal term);
- :func:`refine_statics` keeps the forces and finds the adapted equilibrium from a statics
  solution of the global model, with its contacts.

Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import quick
from .._core.names import MODELS
from .._core.validate import is_concrete
from ..model import body, chain
from ..model.arm import Arm
from ..model.basis import gauss_legendre01, legendre
from ..model.energy import backbone_normal
from .shapes import gap_of, gaps, min_gap, normal_of

MODEL = MODELS[1]
ITERATIONS = 60
PIECE_EXTRA_MODES = 2  # see piece_modes
MAX_STEP = 0.2  # largest change of any scaled unknown in one step
PROXIMAL = 1e-6  # weight of |x - x_start|^2 on forces and contacts: the least change


@dataclasses.dataclass(frozen=True)
class Pieces:
    """The contact-adapted shape of a body (numpy arrays, base to tip).

    Attributes:
        module: (P,) the module of each piece (0-based).
        sigma: (P, 2) each piece's [start, end] arc fraction of its module.
        alpha: (P, n) each piece's modes over its own arc [rad].
        length: (P,) each piece's length [m].
    """

    module: np.ndarray
    sigma: np.ndarray
    alpha: np.ndarray
    length: np.ndarray

    def to_json(self, n_modules: int) -> list:
        """For each module, its pieces as {"sigma": [start, end] (arc fractions of the module),
        "modes": [alpha_1 .. alpha_n] (rad), "length": the piece's length (m)}."""
        return [
            [
                {
                    "sigma": [float(v) for v in self.sigma[p]],
                    "modes": [float(v) for v in self.alpha[p]],
                    "length": float(self.length[p]),
                }
                for p in np.flatnonzero(self.module == j)
            ]
            for j in range(n_modules)
        ]


def layout(modules) -> tuple:
    """The static layout: the module of each break, base to tip (a sorted tuple of ints)."""
    return tuple(int(m) for m in modules)


def _structure(n_modules: int, modules: tuple):
    """The layout's arrays (owner (P,), ends (K,)), int32: each piece's module, and the piece
    that ends at each break. The kernels take them as arrays, not as a static layout, so that
    one compiled program serves every layout of K breaks on M modules (an arm's plan is then
    compiled before its contacts are known: :func:`prefetch`)."""
    counts = np.bincount(np.asarray(modules, dtype=int), minlength=n_modules) + 1
    owner = np.repeat(np.arange(n_modules, dtype=np.int32), counts)
    ends = np.asarray([m + i for i, m in enumerate(modules)], dtype=np.int32)
    return owner, ends


def _module_params(b):
    params = tuple(getattr(b, f) for f in ("EI", "k_axial", "L0", "d"))
    if is_concrete(params):  # numpy: no eager JAX operations (each one a small program)
        return tuple(np.atleast_1d(np.asarray(v)) for v in params)
    return tuple(jnp.atleast_1d(v) for v in params)


def piece_arm(b, owner):
    """The pieces as an :class:`Arm` with the modules' EI and d (L0, k_axial unused)."""
    EI, k, L0, d = (v[owner] for v in _module_params(b))
    return Arm(EI=EI, k_axial=k, L0=L0, d=d, n_modes=piece_modes(b))


def piece_modes(b) -> int:
    """Modes per piece: the body's n_modes + PIECE_EXTRA_MODES. On the planted one-module suite
    (20 scenarios, the planted forces' equilibrium against the exact rod) 3 modes a piece are
    off the rod by a median 4.7e-4 L0 (worst 1.1e-2), 5 by 1.1e-5 (worst 3.1e-4)."""
    return b.n_modes + PIECE_EXTRA_MODES


def _sizes(b, lay):
    M, K, n = body.n_modules(b), lay[1].shape[0], piece_modes(b)
    P = M + K
    return M, K, n, P


def _unpack(b, lay, x):
    M, K, n, P = _sizes(b, lay)
    i = 0
    out = []
    for size in (2 * M, K, K, P * n, K):
        out.append(x[i : i + size])
        i += size
    u, c, f, alpha, mu = out
    return u, c, f, alpha.reshape(P, n), mu


def _scales(b, fmax, fcmax):
    L0 = body.length_scale(b)
    return L0, body.moment_scale(b), jnp.asarray(fmax), jnp.asarray(fcmax)


def _shape(b, lay, x, fmax, fcmax):
    """(forces (M, 2) [N], piece arm, Q of the pieces, contact s in the piece arm, force [N])."""
    M, K, n, P = _sizes(b, lay)
    owner, ends = lay
    u, c, f, alpha, _ = _unpack(b, lay, x)
    forces = u.reshape(M, 2) * jnp.reshape(jnp.asarray(fmax), (-1, 1))
    L = jnp.atleast_1d(body.lengths(b, forces if body.is_arm(b) else forces[0]))
    lo = jnp.zeros(P).at[ends + 1].set(c)
    hi = jnp.ones(P).at[ends].set(c)
    ell = L[owner] * (hi - lo)
    Q = jnp.concatenate([alpha, ell[:, None]], axis=1)
    return forces, piece_arm(b, owner), Q, jnp.asarray(ends + 1.0), f * fcmax, (lo, hi)


def _continuity(n: int, Q, ends):
    """kappa at each break from the left minus from the right [1/m], (K,)."""
    left = Q[ends, :-1] @ np.ones(n) / Q[ends, -1]
    right = Q[ends + 1, :-1] @ ((-1.0) ** np.arange(n)) / Q[ends + 1, -1]
    return left - right


def _equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax):
    M, K, n, P = _sizes(b, lay)
    owner, ends = lay
    L0, m_unit, _, _ = _scales(b, fmax, fcmax)
    forces, arm, Q, s, f_N, _ = _shape(b, lay, x, fmax, fcmax)
    mu = _unpack(b, lay, x)[4] * m_unit * L0 * L0
    empty = jnp.zeros((0,))
    r = chain._equilibrium_residual(arm, Q, forces[owner], s, f_N, empty, jnp.zeros((0, 2)))
    alpha_of = lambda a: _continuity(n, jnp.concatenate([a, Q[:, -1:]], axis=1), ends)  # noqa: E731
    _, pull = jax.vjp(alpha_of, Q[:, :-1])
    r = r + pull(mu)[0]
    frames = chain._frames(arm, Q)
    pts = jax.vmap(lambda t: chain._point(arm, Q, t, frames))(s)
    th = jax.vmap(lambda t: chain._heading(arm, Q, t, frames))(s)
    if K:
        g = jax.vmap(lambda k, p: gap_of(obstacles, k, p))(obstacle_idx, pts)
        nrm = jax.vmap(lambda k, p: normal_of(obstacles, k, p))(obstacle_idx, pts)
        tangency = nrm[:, 0] * jnp.cos(th) + nrm[:, 1] * jnp.sin(th)
    else:  # no contact (perhaps no obstacle): nothing to touch
        g = tangency = empty
    return jnp.concatenate([r.ravel() / m_unit, _continuity(n, Q, ends) * L0, g / L0, tangency])


def _objective(x, b, lay, target, weights, fmax, fcmax):
    L0 = body.length_scale(b)
    _, arm, Q, _, _, _ = _shape(b, lay, x, fmax, fcmax)
    tip = chain._tip_pose(arm, Q)
    d = tip - target
    e = jnp.stack([d[0] / L0, d[1] / L0, jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))])
    return jnp.sqrt(jnp.asarray(weights)) * e


@quick
def _solve_kernel(b, lay, x0, free, obstacles, obstacle_idx, target, weights, fmax, fcmax):
    """Gauss–Newton SQP from x0 with the entries where ``free`` is False held fixed.

    Each step solves [J^T J + D, A^T; A, 0] [dx; nu] = [-J^T e - D (x - x0); -h], with J the
    objective's Jacobian, A the equalities', D the proximal weight on forces and contacts.
    Returns (x, max |h|, |e|^2).
    """
    M, K, _, _ = _sizes(b, lay)
    args = (b, lay, obstacles, obstacle_idx, fmax, fcmax)
    h_fn = lambda x: _equalities(x, *args)  # noqa: E731
    e_fn = lambda x: _objective(x, b, lay, target, weights, fmax, fcmax)  # noqa: E731
    x = _gauss_newton(h_fn, e_fn, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x))), jnp.sum(e_fn(x) ** 2)


def _gauss_newton(h_fn, e_fn, x0, free, n_proximal: int):
    """:func:`_solve_kernel`'s iteration for equalities ``h_fn`` and objective ``e_fn``, the
    first ``n_proximal`` entries (forces and contacts) drawn weakly to x0. Returns x."""
    nx = x0.shape[0]
    prox = jnp.zeros(nx).at[:n_proximal].set(PROXIMAL)
    prox = jnp.where(free, prox, 1.0)
    mask = free.astype(x0.dtype)

    def step(x):
        h, A = h_fn(x), jax.jacfwd(h_fn)(x) * mask
        e, J = e_fn(x), jax.jacfwd(e_fn)(x) * mask
        H = J.T @ J + jnp.diag(prox)
        rhs_x = -(J.T @ e) - prox * (x - x0) * mask
        m = h.shape[0]
        kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m))]])
        dx = jnp.linalg.solve(kkt, jnp.concatenate([rhs_x, -h]))[:nx] * mask
        dx = dx * jnp.minimum(1.0, MAX_STEP / jnp.max(jnp.abs(dx)))  # no leap off the branch
        return x + dx, jnp.max(jnp.abs(h))

    def cond(state):
        i, _, res, dx = state
        return (i < ITERATIONS) & ((res > 1e-14) | (dx > 1e-13))

    def body_fn(state):
        i, x, _, _ = state
        x_new, res = step(x)
        return i + 1, x_new, res, jnp.max(jnp.abs(x_new - x))

    _, x, _, _ = jax.lax.while_loop(cond, body_fn, (0, x0, jnp.inf, jnp.inf))
    return x


def _run(fn, *args, **static):
    """``fn(*args, **static)`` compiled once per shape (``args`` = (body, the layout's arrays,
    ...): every layout of as many breaks shares it, :func:`_structure`), kept in memory and in
    the package's compile cache (:func:`smoothcurve._compile.cache.compiled`), so that a repeat
    run in a fresh process neither traces nor compiles it again."""
    return _cache.compiled(fn, args, static)(*args)


# --- from the global model ------------------------------------------------------------------


def _projected_modes(n: int, alpha_global, lo, hi):
    """Each piece's n modes that reproduce the global curvature (of alpha_global's n_g <= n
    modes) on its arc, (P, n): exact, since a polynomial restricted to a sub-interval keeps its
    degree.

    alpha_p,k = (2k - 1) (hi - lo) sum_i alpha_i int_0^1 P~_{i-1}(lo + (hi - lo) t) P~_{k-1}(t) dt
    """
    n_g = alpha_global.shape[1]
    t, w = gauss_legendre01(max(n, n_g) + 2)
    local = legendre(n, t)  # (n, nodes)
    sig = lo[:, None] + (hi - lo)[:, None] * t[None, :]  # (P, nodes)
    glob = jnp.einsum("pi,ipt->pt", alpha_global, legendre(n_g, sig))  # kappa L_j, (P, nodes)
    k = 2.0 * np.arange(1, n + 1) - 1.0
    return k * (hi - lo)[:, None] * jnp.einsum("pt,kt,t->pk", glob, local, w)


def global_modes(pieces_alpha, lo, hi, owner, n_modules: int, n: int):
    """The n global modes nearest the pieces' curvature (L2 projection per module), (M, n):
    alpha_1 is each module's exact turn. Numpy."""
    n_p = pieces_alpha.shape[1]
    t, w = gauss_legendre01(n + n_p + 2)
    out = np.zeros((n_modules, n))
    k = 2.0 * np.arange(1, n + 1) - 1.0
    shifted = lambda m, x: np.polynomial.legendre.legvander(2.0 * x - 1.0, m - 1).T  # noqa: E731
    for p in range(pieces_alpha.shape[0]):
        width = hi[p] - lo[p]
        sig = lo[p] + width * t
        kappa_L = (pieces_alpha[p] @ shifted(n_p, t)) / width  # kappa L_j
        out[owner[p]] += k * width * (shifted(n, sig) * kappa_L * w).sum(axis=1)
    return out


@quick
def start_vector(b, lay, Q_global, forces, c, f_N, fmax, fcmax):
    """x from a shape of the global model: its forces and contacts, each piece its share of the
    global curvature, mu = 0 (``lay``: :func:`_structure`'s arrays)."""
    M = body.n_modules(b)
    owner, ends = lay
    P = owner.shape[0]
    Qg = jnp.atleast_2d(jnp.asarray(Q_global))
    lo = jnp.zeros(P).at[ends + 1].set(c)
    hi = jnp.ones(P).at[ends].set(c)
    alpha = _projected_modes(piece_modes(b), Qg[owner, :-1], lo, hi)
    u = (jnp.reshape(forces, (M, 2)) / jnp.reshape(jnp.asarray(fmax), (-1, 1))).ravel()
    return jnp.concatenate([u, c, f_N / fcmax, alpha.ravel(), jnp.zeros(ends.shape[0])])


def break_pose(b, pieces: Pieces, module: int, sigma: float):
    """(point [m], heading [rad]) of the pieces' backbone at the break nearest arc fraction
    ``sigma`` of ``module`` (where a contact sits). Numpy."""
    arm = piece_arm(b, pieces.module)
    Q = jnp.asarray(np.column_stack([pieces.alpha, pieces.length]))
    p_base, theta_base, _, _ = chain._frames_jit(arm, Q)
    idx = np.flatnonzero(pieces.module == module)
    p = idx[np.argmin(np.abs(pieces.sigma[idx, 0] - sigma))]
    return np.asarray(p_base[p]), float(theta_base[p])


def points(b, pieces: Pieces, n_per_module: int):
    """Backbone points [m] of the pieces, n_per_module per module equally spaced in arc
    fraction: (M, n_per_module, 2). Numpy."""
    M = body.n_modules(b)
    arm = piece_arm(b, pieces.module)
    Q = jnp.asarray(np.column_stack([pieces.alpha, pieces.length]))
    sig = np.linspace(0.0, 1.0, n_per_module)
    s = []
    for j in range(M):
        idx = np.flatnonzero(pieces.module == j)
        lo, hi = pieces.sigma[idx, 0], pieces.sigma[idx, 1]
        p = np.clip(np.searchsorted(hi, sig, side="left"), 0, idx.size - 1)
        s.append(idx[p] + (sig - lo[p]) / (hi[p] - lo[p]))
    pts = chain._points_jit(arm, Q, jnp.asarray(np.concatenate(s)))
    return np.asarray(pts).reshape(M, n_per_module, 2)


# --- the two solves -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Refined:
    """An equilibrium of the contact-adapted model (numpy values).

    Attributes:
        forces: (M, 2) actuator forces [N].
        pieces: the :class:`Pieces`.
        contact_module: (K,) the module of each contact (0-based).
        contact_sigma: (K,) each contact's arc fraction of its module.
        contact_force: (K,) signed normal forces [N] (model.md §4's convention).
        contact_obstacle: (K,) obstacle indices.
        tip_pose: [x (m), y (m), heading (rad)].
        residual: max |equalities| (scaled: equilibrium / (EI/L0), gaps / L0, ...).
        repulsion_ok: every contact pushes the backbone away from its obstacle.
        min_gap: the smallest dense gap [m].
        in_bounds: every force within [0, force_max] (plans; True for statics).
    """

    forces: np.ndarray
    pieces: Pieces
    contact_module: np.ndarray
    contact_sigma: np.ndarray
    contact_force: np.ndarray
    contact_obstacle: np.ndarray
    tip_pose: np.ndarray
    residual: float
    repulsion_ok: bool
    min_gap: float
    in_bounds: bool = True

    def global_q(self, b) -> np.ndarray:
        """Each module's global modes nearest the pieces' curvature (L2 projection, alpha_1
        the module's exact turn) and its length: q (n + 1,) of a segment, Q (M, n + 1) of an
        arm, for the layouts that take the global model's q."""
        M = body.n_modules(b)
        p = self.pieces
        Q = global_modes(p.alpha, p.sigma[:, 0], p.sigma[:, 1], p.module, M, b.n_modes)
        L = np.bincount(p.module, weights=p.length, minlength=M)
        q = np.column_stack([Q, L])
        return q if body.is_arm(b) else q[0]

    @property
    def contacts(self) -> list:
        """The contacts as (arm coordinate s, force [N], obstacle) triples."""
        return [
            (float(j + c), float(f), int(k))
            for j, c, f, k in zip(
                self.contact_module, self.contact_sigma, self.contact_force,
                self.contact_obstacle, strict=True,
            )
        ]  # fmt: skip


def _contact_inputs(contacts):
    """Sorted (modules, c, f [N], obstacle) from (module, sigma, force, obstacle) tuples."""
    contacts = sorted(contacts, key=lambda k: (k[0], k[1]))
    modules = layout([k[0] for k in contacts])
    c = np.asarray([k[1] for k in contacts], dtype=np.float64)
    f = np.asarray([k[2] for k in contacts], dtype=np.float64)
    idx = np.asarray([k[3] for k in contacts], dtype=np.int32)
    return modules, c, f, idx


def _repulsions(arm, Q, frames, s, f_N, idx, obstacles):
    """Each contact's repulsion F . n_out [N]: its force along the backbone normal, against
    the outward normal of its obstacle ``idx`` at arm coordinate ``s``, (K,)."""
    if not idx.shape[0]:
        return jnp.zeros((0,))

    def repulsion(si, fi, k):
        p = chain._point(arm, Q, si, frames)
        return fi * jnp.dot(
            backbone_normal(chain._heading(arm, Q, si, frames)), normal_of(obstacles, k, p)
        )

    return jax.vmap(repulsion)(s, f_N, idx)


@quick
def _evaluate(b, lay, x, obstacles, idx, fmax, fcmax, n_dense=1001):
    """Forces, the pieces' Q and arcs, the tip, each contact's repulsion F . n_out [N] and the
    smallest gap [m] on n_dense points per piece, for one x (one program)."""
    forces, arm, Q, s, f_N, (lo, hi) = _shape(b, lay, x, fmax, fcmax)
    frames = chain._frames(arm, Q)
    rep = _repulsions(arm, Q, frames, s, f_N, idx, obstacles)
    P = Q.shape[0]
    t = jnp.linspace(0.0, 1.0, n_dense)
    s_dense = (jnp.arange(P)[:, None] + t[None, :]).ravel()
    pts = jax.vmap(lambda si: chain._point(arm, Q, si, frames))(s_dense)
    g = jax.vmap(lambda p: gaps(obstacles, p))(pts) if obstacles.count else jnp.full((1,), jnp.inf)
    return forces, Q, lo, hi, chain._tip_pose(arm, Q), rep, jnp.min(g)


def _finish(b, modules, x, obstacles, idx, fmax, fcmax, residual, in_bounds) -> Refined:
    M = body.n_modules(b)
    lay = _structure(M, modules)
    forces, Q, lo, hi, tip, rep, g = (
        np.asarray(v) for v in _run(_evaluate, b, lay, x, obstacles, idx, fmax, fcmax)
    )
    x = np.asarray(x)
    c = _unpack(b, lay, x)[1]
    pcs = Pieces(module=lay[0], sigma=np.stack([lo, hi], axis=1), alpha=Q[:, :-1], length=Q[:, -1])
    return Refined(
        forces=forces.reshape(M, 2),
        pieces=pcs,
        contact_module=np.asarray(modules, dtype=int),
        contact_sigma=c,
        contact_force=np.asarray(x[2 * M + len(modules) : 2 * M + 2 * len(modules)]) * float(fcmax),
        contact_obstacle=np.asarray(idx),
        tip_pose=tip,
        residual=float(residual),
        repulsion_ok=bool(np.all(rep >= 0.0)),
        min_gap=float(g),
        in_bounds=in_bounds,
    )


def prefetch(problem, n_contacts: int | None = None) -> None:
    """Start compiling, in the background (:func:`smoothcurve._compile.cache.prefetch`), the kernels
    that refine and check a plan of ``problem`` with ``n_contacts`` active contacts (default:
    every contact point of the problem; the kernels take the layout as arrays, so in whichever
    modules the contacts then lie)."""
    b = problem.segment
    if b.follower_force or not problem.obstacles.count:
        return
    K = problem.n_contacts if n_contacts is None else n_contacts
    lay = _structure(body.n_modules(b), layout([0] * K))
    M, K, n, P = _sizes(b, lay)
    f64 = jnp.float64
    x = jax.ShapeDtypeStruct((2 * M + 3 * K + P * n,), f64)
    idx = jax.ShapeDtypeStruct((K,), jnp.int32)
    fmax, fcmax = jax.ShapeDtypeStruct((M,), f64), jax.ShapeDtypeStruct((), f64)
    pose = jax.ShapeDtypeStruct((3,), f64)
    free = jax.ShapeDtypeStruct(x.shape, jnp.bool_)
    kernel = (b, lay, x, free, problem.obstacles, idx, pose, pose, fmax, fcmax)
    _cache.prefetch(_solve_kernel, kernel, {})
    _cache.prefetch(_evaluate, (b, lay, x, problem.obstacles, idx, fmax, fcmax), {})


def refine_plan(problem, Q_global, forces, contacts) -> Refined:
    """The adapted plan nearest a plan of the global model (module docstring).

    ``contacts``: the plan's active contacts as (module, sigma, force [N], obstacle). Forces
    that leave [0, force_max] are held at the bound and the solve is repeated (at most 2 M
    times), so the answer keeps the actuators' limits; ``in_bounds`` says whether it does.
    """
    b = problem.segment
    M = body.n_modules(b)
    modules, c, f, idx = _contact_inputs(contacts)
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    lay = _structure(M, modules)
    x0 = _cache.call(start_vector, b, lay, Q_global, forces, c, f, fmax, fcmax)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    x, res, in_bounds = resolve(
        b, modules, x0, problem.obstacles, idx, problem.target, weights, fmax, fcmax
    )
    return _finish(b, modules, x, problem.obstacles, idx, fmax, fcmax, res, in_bounds)


def refine_statics(b, forces, obstacles, Q_global, contacts) -> Refined:
    """The adapted equilibrium under fixed ``forces`` (M, 2) [N], from a global-model
    equilibrium ``Q_global`` with its active ``contacts`` (module, sigma, force [N], obstacle)."""
    M = body.n_modules(b)
    modules, c, f, idx = _contact_inputs(contacts)
    fmax = np.ones(M)
    fcmax = np.asarray(body.stiffness_scale(b) / body.length_scale(b) ** 2, dtype=np.float64)
    lay = _structure(M, modules)
    F = np.asarray(forces, np.float64)
    x0 = _cache.call(start_vector, b, lay, Q_global, F, c, f, fmax, fcmax)
    free = np.arange(x0.shape[0]) >= 2 * M
    zero = np.zeros(3)
    x, res, _ = _run(_solve_kernel, b, lay, x0, free, obstacles, idx, zero, zero, fmax, fcmax)
    return _finish(b, modules, x, obstacles, idx, fmax, fcmax, res, True)


# --- warm starts: a replan from the last answer (smoothcurve.planning.replan) ------------------


def vector(forces, c, f_N, alpha, mu, fmax, fcmax) -> np.ndarray:
    """The unknowns x (module docstring) of given parts, numpy: forces (M, 2) [N], the breaks'
    arc fractions c (K,) and forces f_N (K,) [N], the pieces' modes alpha (P, n) and the
    continuity multipliers mu (K,) (scaled, as in x), for the bounds fmax (M,) and fcmax [N]."""
    fmax = np.asarray(fmax, dtype=np.float64)
    u = (np.reshape(np.asarray(forces, np.float64), (fmax.shape[0], 2)) / fmax[:, None]).ravel()
    f = np.asarray(f_N, np.float64) / float(fcmax)
    return np.concatenate([u, np.asarray(c, np.float64), f, np.ravel(alpha), np.asarray(mu)])


def _arcs(n_modules: int, modules, c):
    """Each piece's (module, start, end arc fraction) for breaks of ``modules`` at ``c``."""
    owner, ends = _structure(n_modules, modules)
    lo, hi = np.zeros(owner.shape[0]), np.ones(owner.shape[0])
    lo[ends + 1], hi[ends] = c, c
    return owner, lo, hi


def drop_breaks(b, modules, x, keep):
    """(modules, x) with only the breaks where ``keep`` (K,) is True: the pieces on either side
    of each dropped break become one, with the modes nearest the two pieces' curvature (an L2
    projection on the merged arc; curvature times module length is kept). Forces, the kept
    breaks' c, f and mu are kept. Numpy."""
    M = body.n_modules(b)
    lay = _structure(M, modules)
    u, c, f, alpha, mu = _unpack(b, lay, np.asarray(x))
    keep = np.asarray(keep, bool)
    owner, lo, hi = _arcs(M, modules, c)
    kept = tuple(m for m, k in zip(modules, keep, strict=True) if k)
    new_owner, new_lo, new_hi = _arcs(M, kept, c[keep])
    n = alpha.shape[1]
    t, w = gauss_legendre01(4 * n + 8)  # the merged curvature has a kink: many nodes
    shifted = lambda m, s: np.polynomial.legendre.legvander(2.0 * s - 1.0, m - 1)  # noqa: E731
    k = 2.0 * np.arange(1, n + 1) - 1.0
    new_alpha = np.zeros((new_owner.shape[0], n))
    for p in range(new_owner.shape[0]):
        width = new_hi[p] - new_lo[p]
        sig = new_lo[p] + width * t
        mine = np.flatnonzero(owner == new_owner[p])
        old = mine[np.clip(np.searchsorted(hi[mine], sig, side="left"), 0, mine.size - 1)]
        tau = (sig - lo[old]) / (hi[old] - lo[old])
        kappa_L = np.einsum("tk,tk->t", alpha[old], shifted(n, tau)) / (hi[old] - lo[old])
        new_alpha[p] = k * width * (shifted(n, t) * (kappa_L * w)[:, None]).sum(axis=0)
    x_new = np.concatenate([u, c[keep], f[keep], new_alpha.ravel(), mu[keep]])
    return kept, x_new


def _bound_rounds(n_forces: int, x0, solve):
    """:func:`refine_plan`'s handling of the actuators' bounds around ``solve(x0, free)`` ->
    (x, residual): forces that leave [0, 1] (scaled) are held at the bound and the solve
    repeated, at most ``n_forces`` more times. Returns (x, residual, in_bounds), numpy."""
    x0 = np.array(x0, dtype=np.float64)
    free = np.ones(x0.shape[0], bool)
    for _ in range(n_forces + 1):
        x, res = solve(x0, free)
        u = x[:n_forces]
        out = free[:n_forces] & ((u < 0.0) | (u > 1.0))
        if not out.any():
            return x, res, True
        free[:n_forces] &= ~out
        x0[:n_forces] = np.where(out, np.clip(u, 0.0, 1.0), x0[:n_forces])
    return x, res, False


def resolve(b, modules, x0, obstacles, obstacle_idx, target, weights, fmax, fcmax, run=None):
    """:func:`refine_plan` from an x of this layout (a previous answer) instead of a shape of
    the global model: the same compiled kernel, the same bounds. ``modules``: the break
    layout (:func:`layout`); ``target`` [m, m, rad], ``weights`` (3,), ``fmax`` (M,) [N],
    ``fcmax`` [N]; ``run``: a :class:`Programs` (default: the package's cache, looked up at
    every call). Returns (x, residual, in_bounds), numpy."""
    lay = _structure(body.n_modules(b), modules)
    run = _run if run is None else run

    def solve(start, free):
        x, res, _ = run(
            _solve_kernel, b, lay, start, free, obstacles, obstacle_idx, target, weights,
            fmax, fcmax,
        )  # fmt: skip
        return np.asarray(x), float(res)

    return _bound_rounds(2 * body.n_modules(b), x0, solve)


def statics_from(b, modules, x_start, u, obstacles, obstacle_idx, fmax, fcmax, run=None):
    """The adapted statics of the scaled forces ``u`` (2 M,) (forces / fmax), warm from
    ``x_start`` (a previous answer of this layout, its breaks as the contacts): the kernel
    with the forces held and no objective, as :func:`refine_statics` runs it, but from the
    pieces rather than from global modes. ``run`` as in :func:`resolve`. Returns (x,
    residual), numpy."""
    M = body.n_modules(b)
    run = _run if run is None else run
    lay = _structure(M, modules)
    x0 = np.array(x_start, dtype=np.float64)
    x0[: 2 * M] = u
    free = np.arange(x0.shape[0]) >= 2 * M
    zero = np.zeros(3)
    x, res, _ = run(
        _solve_kernel, b, lay, x0, free, obstacles, obstacle_idx, zero, zero, fmax, fcmax
    )  # fmt: skip
    return np.asarray(x), float(res)


def warm_check(b, lay, x, x_statics, obstacles, obstacle_idx, fmax, fcmax, n_dense):
    """What a warm answer is judged by, in one program: of the plan ``x``, the forces (M, 2)
    [N], the pieces' Q and arcs (lo, hi), the tip, each contact's repulsion F . n_out [N] and
    the exact smallest gap [m] (:func:`smoothcurve.contact.shapes.min_gap` on the pieces,
    ``n_dense`` samples a piece, its lowest minima refined); of the statics ``x_statics``
    (:func:`statics_from`), its tip and the sign and log |det| of its equalities' Jacobian in
    the unknowns other than the forces. That square matrix is singular where the branch of
    equilibria folds or bifurcates, so two equilibria with the same sign lie on the same side
    of every such point passed an even number of times (in particular, of none).

    Compiled with the package's full optimisation (not :func:`quick`): it runs at every
    replan, and its dense check costs several times as much without it.
    """
    M = body.n_modules(b)
    nu = 2 * M
    forces, arm, Q, s, f_N, (lo, hi) = _shape(b, lay, x, fmax, fcmax)
    frames = chain._frames(arm, Q)
    rep = _repulsions(arm, Q, frames, s, f_N, obstacle_idx, obstacles)

    def rows(y):
        return _equalities(
            jnp.concatenate([x_statics[:nu], y]), b, lay, obstacles, obstacle_idx, fmax, fcmax
        )

    sign, logdet = jnp.linalg.slogdet(jax.jacfwd(rows)(x_statics[nu:]))
    _, arm_s, Q_s, _, _, _ = _shape(b, lay, x_statics, fmax, fcmax)
    return dict(
        forces=forces,
        Q=Q,
        lo=lo,
        hi=hi,
        tip=chain._tip_pose(arm, Q),
        repulsion=rep,
        min_gap=min_gap(arm, Q, obstacles, n_dense)[0],
        statics_tip=chain._tip_pose(arm_s, Q_s),
        sign=sign,
        logdet=logdet,
    )


def judged(b, modules, x, x_statics, obstacles, obstacle_idx, fmax, fcmax, residual, in_bounds,
           n_dense: int = 1001, run=None):  # fmt: skip
    """The :class:`Refined` of a warm answer ``x`` (:func:`resolve`'s ``residual`` and
    ``in_bounds``) and what :func:`warm_check` found of it and of its statics ``x_statics``:
    (Refined, {"repulsion" (K,) [N], "statics_tip" [m, m, rad], "sign", "logdet"}). One
    program run (``run`` as in :func:`resolve`); the rest is numpy."""
    M, K = body.n_modules(b), len(modules)
    lay = _structure(M, modules)
    args = (b, lay, x, x_statics, obstacles, obstacle_idx, fmax, fcmax)
    run = _run if run is None else run
    out = {k: np.asarray(v) for k, v in run(warm_check, *args, n_dense=n_dense).items()}
    Q = out["Q"]
    pieces = Pieces(
        module=lay[0], sigma=np.stack([out["lo"], out["hi"]], axis=1), alpha=Q[:, :-1],
        length=Q[:, -1],
    )  # fmt: skip
    x = np.asarray(x)
    ref = Refined(
        forces=out["forces"].reshape(M, 2),
        pieces=pieces,
        contact_module=np.asarray(modules, dtype=int),
        contact_sigma=x[2 * M : 2 * M + K],
        contact_force=x[2 * M + K : 2 * M + 2 * K] * float(fcmax),
        contact_obstacle=np.asarray(obstacle_idx),
        tip_pose=out["tip"],
        residual=float(residual),
        repulsion_ok=bool(np.all(out["repulsion"] >= 0.0)),
        min_gap=float(out["min_gap"]),
        in_bounds=bool(in_bounds),
    )
    extra = {k: out[k] for k in ("repulsion", "statics_tip", "sign", "logdet")}
    return ref, extra


def global_start(b, modules, Q_global, forces, c, f_N, fmax, fcmax) -> np.ndarray:
    """:func:`start_vector` for the break layout ``modules`` (:func:`layout`): x of a shape of
    the global model, numpy."""
    lay = _structure(body.n_modules(b), modules)
    args = (b, lay, Q_global, forces, np.asarray(c), np.asarray(f_N), fmax, fcmax)
    return np.asarray(_cache.call(start_vector, *args))


class Programs:
    """The compiled programs of one caller that runs them many times (a replanner), called
    with their leaves as they are (:func:`smoothcurve._compile.cache.executable`): a call costs
    a flatten and a dict look-up, where :func:`_run` builds the program's key and puts every
    NumPy leaf on the device. ``programs(fn, *args, **static)`` is ``fn(*args, **static)``."""

    def __init__(self):
        self._programs: dict = {}

    def __call__(self, fn, *args, **static):
        leaves, treedef = jax.tree_util.tree_flatten(args)
        shapes = tuple((np.shape(v), getattr(v, "dtype", type(v))) for v in leaves)
        key = (fn.__name__, treedef, tuple(sorted(static.items())), shapes)
        program = self._programs.get(key)
        if program is None:
            program = self._programs[key] = _cache.executable(fn, args, static)
        return program(*leaves)


# --- every start at once: the multi-start in the adapted model -------------------------------


def _masked_equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax, active, c0):
    """:func:`_equalities` with the breaks where ``active`` is False held as plain splits:
    their rows gap = 0 and tangency become c = c0 and f = 0 (the curvature stays continuous
    there, so such a break changes the shape's resolution, not the equilibrium)."""
    h = _equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax)
    K = active.shape[0]
    if K == 0:
        return h
    _, c, f, _, _ = _unpack(b, lay, x)
    gap = jnp.where(active, h[-2 * K : -K], c - c0)
    tangency = jnp.where(active, h[-K:], f)
    return jnp.concatenate([h[: -2 * K], gap, tangency])


def _refine_one(b, lay, Q_global, forces, c, f_N, active, obstacles, obstacle_idx, target,
                weights, R, fmax, fcmax):  # fmt: skip
    """One start of :func:`refine_starts`, traced: the start vector, the Gauss–Newton solve
    with the actuators' bounds held where they are left (as :func:`refine_plan` does, at most
    2 M + 1 rounds), and the checks of :func:`_evaluate`."""
    M, K, _, _ = _sizes(b, lay)
    nu = 2 * M
    x0 = start_vector(b, lay, Q_global, forces, c, f_N, fmax, fcmax)

    def h_fn(x):
        return _masked_equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax, active, c)

    e_fn = lambda x: _objective(x, b, lay, target, weights, fmax, fcmax)  # noqa: E731
    free0 = jnp.ones(x0.shape[0], bool)  # a plain split's c and f are held by its rows

    def cond(state):
        r, _, _, _, done = state
        return (r < nu + 1) & ~done

    def round_(state):
        r, start, free, _, _ = state
        x = _gauss_newton(h_fn, e_fn, start, free, nu + 2 * K)
        u = x[:nu]
        out = free[:nu] & ((u < 0.0) | (u > 1.0))
        free = free.at[:nu].set(free[:nu] & ~out)
        start = start.at[:nu].set(jnp.where(out, jnp.clip(u, 0.0, 1.0), start[:nu]))
        return r + 1, start, free, x, ~jnp.any(out)

    _, _, _, x, in_bounds = jax.lax.while_loop(cond, round_, (0, x0, free0, x0, jnp.asarray(False)))
    forces, Q, lo, hi, tip, rep, _ = _evaluate(b, lay, x, obstacles, obstacle_idx, fmax, fcmax,
                                               n_dense=2)  # fmt: skip
    # the dense check of the pieces as an arm: sampled, then each sampled minimum refined
    g = min_gap(piece_arm(b, lay[0]), Q, obstacles, DENSE_PER_PIECE)[0]
    e = e_fn(x)
    u = x[:nu]
    return dict(
        x=x,
        residual=jnp.max(jnp.abs(h_fn(x))),
        in_bounds=in_bounds,
        forces=forces,
        alpha=Q[:, :-1],
        length=Q[:, -1],
        lo=lo,
        hi=hi,
        tip=tip,
        repulsion_ok=jnp.all(jnp.where(active, rep, 0.0) >= 0.0),
        min_gap=g,
        cost=jnp.sum(e**2) + R * jnp.sum(u**2),
    )


def _refine_many(b, owner, ends, Q_global, forces, c, f_N, active, obstacles, obstacle_idx,
                 target, weights, R, fmax, fcmax):  # fmt: skip
    """:func:`_refine_one` of every start (the leading axis of the layouts and the starts):
    one ``vmap``, one program."""

    def one(o, e, Q, F, ci, fi, a, k):
        return _refine_one(b, (o, e), Q, F, ci, fi, a, obstacles, k, target, weights, R, fmax,
                           fcmax)  # fmt: skip

    return jax.vmap(one)(owner, ends, Q_global, forces, c, f_N, active, obstacle_idx)


MIN_PIECE = 1e-3  # of a module: an inactive break is put no nearer than this to another
DENSE_PER_PIECE = 257  # samples of each piece's gap before its minima are refined


def _start_layout(b, s, f, active, obstacle):
    """One start's breaks from the global model's contact slots (arm coordinates ``s``,
    forces [N], activity, obstacles): the active contacts where they are, each inactive slot
    a plain split in the middle of the longest piece; sorted base to tip. Returns (modules, c,
    f, active, obstacle) as numpy arrays."""
    M = body.n_modules(b)
    breaks = []
    for si, fi, oi in zip(s, f, obstacle, strict=True):
        j = min(int(np.floor(si)), M - 1) if M > 1 else 0
        breaks.append((j, float(np.clip(si - j, MIN_PIECE, 1.0 - MIN_PIECE)), float(fi), int(oi)))
    chosen = [k for k, a in zip(breaks, active, strict=True) if a]
    flags = [True] * len(chosen)
    for k, a in zip(breaks, active, strict=True):
        if a:
            continue
        ends = sorted(chosen, key=lambda t: (t[0], t[1]))
        best, where = -1.0, (0, 0.5)
        for j in range(M):
            cuts = [0.0] + [t[1] for t in ends if t[0] == j] + [1.0]
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
                if hi - lo > best:
                    best, where = hi - lo, (j, 0.5 * (lo + hi))
        chosen.append((where[0], where[1], 0.0, k[3]))
        flags.append(False)
    order = sorted(range(len(chosen)), key=lambda i: (chosen[i][0], chosen[i][1]))
    pick = [chosen[i] for i in order]
    return (
        np.asarray([t[0] for t in pick], dtype=int),
        np.asarray([t[1] for t in pick], dtype=np.float64),
        np.asarray([t[2] for t in pick], dtype=np.float64),
        np.asarray([flags[i] for i in order], dtype=bool),
        np.asarray([t[3] for t in pick], dtype=np.int32),
    )


def refine_starts(problem, starts: dict) -> dict:
    """Every start of a global multi-start solved again in the contact-adapted model, at once.

    ``starts``: the global planner's per-start arrays (``forces``, ``q``, ``contact_sigma`` (arm
    coordinates), ``contact_force`` [N], ``contact_active``, ``contact_obstacle``). Each start
    keeps its contact slots: an active contact becomes a break with gap = 0 and tangency, an
    inactive slot a plain split (:func:`_masked_equalities`), so every start has
    ``problem.n_contacts`` breaks and one compiled ``vmap`` (:func:`_refine_many`) solves them
    all; the global shape seeds each piece (its curvature, exactly). Returns numpy arrays, one
    row a start: ``forces`` (M, 2) [N], ``alpha`` (P, n), ``length`` (P,) [m], ``lo``/``hi``
    (P,) each piece's arc, ``owner`` (P,) its module, ``modules``/``c``/``f``/``active``/
    ``obstacle`` (K,) the breaks (f [N]), ``tip`` [m, m, rad], ``residual``, ``in_bounds``,
    ``repulsion_ok``, ``min_gap`` [m] and ``cost`` (the weighted tip error squared plus R |u|^2),
    and ``compile_s`` and ``solve_s`` [s] (building or loading the program, and running it).
    """
    b = problem.segment
    M = body.n_modules(b)
    S = np.asarray(starts["forces"]).shape[0]
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    rows = [
        _start_layout(b, starts["contact_sigma"][i], starts["contact_force"][i],
                      starts["contact_active"][i], starts["contact_obstacle"][i])
        for i in range(S)
    ]  # fmt: skip
    modules, c, f, active, obstacle = (np.stack([r[k] for r in rows]) for k in range(5))
    lays = [_structure(M, layout(m)) for m in modules]
    owner = np.stack([lay[0] for lay in lays])
    ends = np.stack([lay[1] for lay in lays])
    Q = np.asarray(starts["q"], dtype=np.float64).reshape(S, M, -1)
    forces = np.asarray(starts["forces"], dtype=np.float64).reshape(S, M, 2)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    R = np.asarray(problem.weights.R, dtype=np.float64)
    target = np.asarray(problem.target, dtype=np.float64)
    args = (b, owner, ends, Q, forces, c, f, active, problem.obstacles, obstacle, target,
            weights, R, fmax, fcmax)  # fmt: skip
    t0 = time.perf_counter()
    program = _cache.compiled(_refine_many, args, {})
    t1 = time.perf_counter()
    out = {k: np.asarray(v) for k, v in program(*args).items()}
    out["compile_s"], out["solve_s"] = t1 - t0, time.perf_counter() - t1
    K = c.shape[1]
    x = out["x"]
    out.update(owner=owner, modules=modules, active=active, obstacle=obstacle,
               c=x[:, 2 * M : 2 * M + K],
               f=x[:, 2 * M + K : 2 * M + 2 * K] * float(fcmax))  # fmt: skip
    return out


def refined_of(out: dict, i: int) -> Refined:
    """Start ``i`` of :func:`refine_starts` as a :class:`Refined` (its active contacts)."""
    a = out["active"][i]
    pieces = Pieces(
        module=out["owner"][i],
        sigma=np.stack([out["lo"][i], out["hi"][i]], axis=1),
        alpha=out["alpha"][i],
        length=out["length"][i],
    )
    M = int(out["owner"][i].max()) + 1
    return Refined(
        forces=out["forces"][i].reshape(M, 2),
        pieces=pieces,
        contact_module=out["modules"][i][a],
        contact_sigma=out["c"][i][a],
        contact_force=out["f"][i][a],
        contact_obstacle=out["obstacle"][i][a],
        tip_pose=out["tip"][i],
        residual=float(out["residual"][i]),
        repulsion_ok=bool(out["repulsion_ok"][i]),
        min_gap=float(out["min_gap"][i]),
        in_bounds=bool(out["in_bounds"][i]),
    )


def prefetch_starts(problem, n_starts: int) -> None:
    """Start compiling :func:`refine_starts`'s program for ``n_starts`` starts of ``problem``
    in the background (:func:`smoothcurve._compile.cache.prefetch`)."""
    b = problem.segment
    if b.follower_force or not problem.obstacles.count:
        return
    M, K = body.n_modules(b), problem.n_contacts
    P = M + K
    f64, i32 = jnp.float64, jnp.int32
    shape = jax.ShapeDtypeStruct
    args = (
        b, shape((n_starts, P), i32), shape((n_starts, K), i32),
        shape((n_starts, M, b.n_modes + 1), f64), shape((n_starts, M, 2), f64),
        shape((n_starts, K), f64), shape((n_starts, K), f64), shape((n_starts, K), jnp.bool_),
        problem.obstacles, shape((n_starts, K), i32), shape((3,), f64), shape((3,), f64),
        shape((), f64), shape((M,), f64), shape((), f64),
    )  # fmt: skip
    _cache.prefetch(_refine_many, args, {})


def answer_of(problem, out: dict, i: int) -> Refined:
    """Start ``i`` of :func:`refine_starts` as a plan's answer: its :class:`Refined`, with the
    plain splits of its unused contact slots removed. Those pieces are merged
    (:func:`drop_breaks`) and the plan is solved again from there in the layout of its active
    contacts alone (:func:`resolve`, a few steps), so that every break of the answer is a
    contact."""
    if out["active"][i].all():
        return refined_of(out, i)
    b = problem.segment
    M = body.n_modules(b)
    keep = out["active"][i]
    modules, x0 = drop_breaks(b, layout(out["modules"][i]), out["x"][i], keep)
    idx = np.asarray(out["obstacle"][i][keep], dtype=np.int32)
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    x, res, in_bounds = resolve(
        b, modules, x0, problem.obstacles, idx, problem.target, weights, fmax, fcmax
    )
    return _finish(b, modules, x, problem.obstacles, idx, fmax, fcmax, res, in_bounds)

"""The contact-adapted equilibrium: the unknowns, the equalities and the compiled kernel.

The shape is :mod:`smoothcurve.model.pieces`' (each module split at its contacts into pieces,
each contact on a break). The pieces are an arm chain whose piece p of module j carries module
j's EI and actuator couple M_a,j (which does work on the module's total turn, the sum of its
pieces' alpha_1), and the break conditions kappa_p(1) = kappa_{p+1}(0) are imposed with a
multiplier mu (a Galerkin solution on the continuous-curvature subspace; mu -> 0 as modes are
added). One compiled kernel (:func:`solve_kernel`), a Gauss–Newton SQP, serves plans and
statics:

    unknowns x = [u (2 M), c (K), f (K), alpha (P n), mu (K)]
    equalities: equilibrium + C^T mu, continuity, gap(c_i) = 0, tangency dg/ds(c_i) = 0
    objective:  the planner's weighted tip-pose error (plans) or none (statics)

u are the actuator forces scaled by their bounds, c the breaks' arc fractions of their modules,
f the contacts' normal forces scaled by the contact-force bound. Lengths in m, forces in N,
moments in N m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..._compile import cache as _cache
from ..._core.jit import quick
from ...model import body, chain
from ...model.energy import backbone_normal
from ...model.pieces import continuity, piece_arm, piece_modes, projected_modes
from ..shapes import gap_of, gaps, normal_of

ITERATIONS = 60
MAX_STEP = 0.2  # largest change of any scaled unknown in one step
PROXIMAL = 1e-6  # weight of |x - x_start|^2 on forces and contacts: the least change


def sizes(b, lay):
    M, K, n = body.n_modules(b), lay[1].shape[0], piece_modes(b)
    P = M + K
    return M, K, n, P


def unpack(b, lay, x):
    M, K, n, P = sizes(b, lay)
    i = 0
    out = []
    for size in (2 * M, K, K, P * n, K):
        out.append(x[i : i + size])
        i += size
    u, c, f, alpha, mu = out
    return u, c, f, alpha.reshape(P, n), mu


def scales(b, fmax, fcmax):
    L0 = body.length_scale(b)
    return L0, body.moment_scale(b), jnp.asarray(fmax), jnp.asarray(fcmax)


def configuration(b, lay, x, fmax, fcmax):
    """(forces (M, 2) [N], piece arm, Q of the pieces, contact s in the piece arm, force [N])."""
    M, K, n, P = sizes(b, lay)
    owner, ends = lay
    u, c, f, alpha, _ = unpack(b, lay, x)
    forces = u.reshape(M, 2) * jnp.reshape(jnp.asarray(fmax), (-1, 1))
    L = jnp.atleast_1d(body.lengths(b, forces if body.is_arm(b) else forces[0]))
    lo = jnp.zeros(P).at[ends + 1].set(c)
    hi = jnp.ones(P).at[ends].set(c)
    ell = L[owner] * (hi - lo)
    Q = jnp.concatenate([alpha, ell[:, None]], axis=1)
    return forces, piece_arm(b, owner), Q, jnp.asarray(ends + 1.0), f * fcmax, (lo, hi)


def equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax):
    M, K, n, P = sizes(b, lay)
    owner, ends = lay
    L0, m_unit, _, _ = scales(b, fmax, fcmax)
    forces, arm, Q, s, f_N, _ = configuration(b, lay, x, fmax, fcmax)
    mu = unpack(b, lay, x)[4] * m_unit * L0 * L0
    empty = jnp.zeros((0,))
    r = chain._equilibrium_residual(arm, Q, forces[owner], s, f_N, empty, jnp.zeros((0, 2)))
    alpha_of = lambda a: continuity(n, jnp.concatenate([a, Q[:, -1:]], axis=1), ends)  # noqa: E731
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
    return jnp.concatenate([r.ravel() / m_unit, continuity(n, Q, ends) * L0, g / L0, tangency])


def objective(x, b, lay, target, weights, fmax, fcmax):
    L0 = body.length_scale(b)
    _, arm, Q, _, _, _ = configuration(b, lay, x, fmax, fcmax)
    tip = chain._tip_pose(arm, Q)
    d = tip - target
    e = jnp.stack([d[0] / L0, d[1] / L0, jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))])
    return jnp.sqrt(jnp.asarray(weights)) * e


@quick
def solve_kernel(b, lay, x0, free, obstacles, obstacle_idx, target, weights, fmax, fcmax):
    """Gauss–Newton SQP from x0 with the entries where ``free`` is False held fixed.

    Each step solves [J^T J + D, A^T; A, 0] [dx; nu] = [-J^T e - D (x - x0); -h], with J the
    objective's Jacobian, A the equalities', D the proximal weight on forces and contacts.
    Returns (x, max |h|, |e|^2).
    """
    M, K, _, _ = sizes(b, lay)
    args = (b, lay, obstacles, obstacle_idx, fmax, fcmax)
    h_fn = lambda x: equalities(x, *args)  # noqa: E731
    e_fn = lambda x: objective(x, b, lay, target, weights, fmax, fcmax)  # noqa: E731
    x = gauss_newton(h_fn, e_fn, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x))), jnp.sum(e_fn(x) ** 2)


def gauss_newton(h_fn, e_fn, x0, free, n_proximal: int):
    """:func:`solve_kernel`'s iteration for equalities ``h_fn`` and objective ``e_fn``, the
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


def run_program(fn, *args, **static):
    """``fn(*args, **static)`` compiled once per shape (``args`` = (body, the layout's arrays,
    ...): every layout of as many breaks shares it, :func:`structure`), kept in memory and in
    the package's compile cache (:func:`smoothcurve._compile.cache.compiled`), so that a repeat
    run in a fresh process neither traces nor compiles it again."""
    return _cache.compiled(fn, args, static)(*args)


@quick
def start_vector(b, lay, Q_global, forces, c, f_N, fmax, fcmax):
    """x from a shape of the global model: its forces and contacts, each piece its share of the
    global curvature, mu = 0 (``lay``: :func:`structure`'s arrays)."""
    M = body.n_modules(b)
    owner, ends = lay
    P = owner.shape[0]
    Qg = jnp.atleast_2d(jnp.asarray(Q_global))
    lo = jnp.zeros(P).at[ends + 1].set(c)
    hi = jnp.ones(P).at[ends].set(c)
    alpha = projected_modes(piece_modes(b), Qg[owner, :-1], lo, hi)
    u = (jnp.reshape(forces, (M, 2)) / jnp.reshape(jnp.asarray(fmax), (-1, 1))).ravel()
    return jnp.concatenate([u, c, f_N / fcmax, alpha.ravel(), jnp.zeros(ends.shape[0])])


def vector(forces, c, f_N, alpha, mu, fmax, fcmax) -> np.ndarray:
    """The unknowns x (module docstring) of given parts, numpy: forces (M, 2) [N], the breaks'
    arc fractions c (K,) and forces f_N (K,) [N], the pieces' modes alpha (P, n) and the
    continuity multipliers mu (K,) (scaled, as in x), for the bounds fmax (M,) and fcmax [N]."""
    fmax = np.asarray(fmax, dtype=np.float64)
    u = (np.reshape(np.asarray(forces, np.float64), (fmax.shape[0], 2)) / fmax[:, None]).ravel()
    f = np.asarray(f_N, np.float64) / float(fcmax)
    return np.concatenate([u, np.asarray(c, np.float64), f, np.ravel(alpha), np.asarray(mu)])


def repulsions(arm, Q, frames, s, f_N, idx, obstacles):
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
def evaluate(b, lay, x, obstacles, idx, fmax, fcmax, n_dense=1001):
    """Forces, the pieces' Q and arcs, the tip, each contact's repulsion F . n_out [N] and the
    smallest gap [m] on n_dense points per piece, for one x (one program)."""
    forces, arm, Q, s, f_N, (lo, hi) = configuration(b, lay, x, fmax, fcmax)
    frames = chain._frames(arm, Q)
    rep = repulsions(arm, Q, frames, s, f_N, idx, obstacles)
    P = Q.shape[0]
    t = jnp.linspace(0.0, 1.0, n_dense)
    s_dense = (jnp.arange(P)[:, None] + t[None, :]).ravel()
    pts = jax.vmap(lambda si: chain._point(arm, Q, si, frames))(s_dense)
    g = jax.vmap(lambda p: gaps(obstacles, p))(pts) if obstacles.count else jnp.full((1,), jnp.inf)
    return forces, Q, lo, hi, chain._tip_pose(arm, Q), rep, jnp.min(g)


class Programs:
    """The compiled programs of one caller that runs them many times (a replanner), called
    with their leaves as they are (:func:`smoothcurve._compile.cache.executable`): a call costs
    a flatten and a dict look-up, where :func:`run_program` builds the program's key and puts every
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


@quick
def compliance_kernel(b, lay, x, obstacles, obstacle_idx, fmax, fcmax):
    """The tip compliance d(tip pose)/d(tip wrench) (3, 3) of the adapted equilibrium ``x``
    with its contacts held (they slide on their obstacles; the forces stay): the implicit
    function theorem on :func:`equalities` with a dead force (Fx, Fy) [N] and a couple Mz
    [N m] at the tip, whose generalized forces on the pieces' modes are the gradient of their
    work w . (x_tip, y_tip, heading_tip). Rows x [m], y [m], heading [rad]."""
    nu = 2 * body.n_modules(b)
    m_unit = scales(b, fmax, fcmax)[1]

    def rows(y, w):
        xx = jnp.concatenate([x[:nu], y])
        h = equalities(xx, b, lay, obstacles, obstacle_idx, fmax, fcmax)
        _, arm, Q, _, _, _ = configuration(b, lay, xx, fmax, fcmax)
        work = lambda a: w @ chain._tip_pose(arm, jnp.concatenate([a, Q[:, -1:]], axis=1))  # noqa: E731
        load = jax.grad(work)(Q[:, :-1]).ravel() / m_unit
        return h.at[: load.shape[0]].add(load)

    def tip(y):
        _, arm, Q, _, _, _ = configuration(b, lay, jnp.concatenate([x[:nu], y]), fmax, fcmax)
        return chain._tip_pose(arm, Q)

    y, w0 = x[nu:], jnp.zeros(3)
    dy = -jnp.linalg.solve(jax.jacfwd(rows)(y, w0), jax.jacfwd(rows, argnums=1)(y, w0))
    return jax.jacfwd(tip)(y) @ dy

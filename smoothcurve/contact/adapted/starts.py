"""The multi-start in the contact-adapted model: every start of a global multi-start solved
again in the adapted model at once (one compiled ``vmap``), and a start as a plan's answer.

Lengths in m, forces in N.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ..._compile import cache as _cache
from ...model import body
from ...model.pieces import Pieces, layout, piece_arm, structure
from ..shapes import min_gap
from .kernel import equalities, evaluate, gauss_newton, objective, sizes, start_vector, unpack
from .refine import Refined, drop_breaks, finish, resolve


def masked_equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax, active, c0):
    """:func:`equalities` with the breaks where ``active`` is False held as plain splits:
    their rows gap = 0 and tangency become c = c0 and f = 0 (the curvature stays continuous
    there, so such a break changes the shape's resolution, not the equilibrium)."""
    h = equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax)
    K = active.shape[0]
    if K == 0:
        return h
    _, c, f, _, _ = unpack(b, lay, x)
    gap = jnp.where(active, h[-2 * K : -K], c - c0)
    tangency = jnp.where(active, h[-K:], f)
    return jnp.concatenate([h[: -2 * K], gap, tangency])


def _refine_one(b, lay, Q_global, forces, c, f_N, active, obstacles, obstacle_idx, target,
                weights, R, fmax, fcmax):  # fmt: skip
    """One start of :func:`refine_starts`, traced: the start vector, the Gauss–Newton solve
    with the actuators' bounds held where they are left (as :func:`refine_plan` does, at most
    2 M + 1 rounds), and the checks of :func:`evaluate`."""
    M, K, _, _ = sizes(b, lay)
    nu = 2 * M
    x0 = start_vector(b, lay, Q_global, forces, c, f_N, fmax, fcmax)

    def h_fn(x):
        return masked_equalities(x, b, lay, obstacles, obstacle_idx, fmax, fcmax, active, c)

    e_fn = lambda x: objective(x, b, lay, target, weights, fmax, fcmax)  # noqa: E731
    free0 = jnp.ones(x0.shape[0], bool)  # a plain split's c and f are held by its rows

    def cond(state):
        r, _, _, _, done = state
        return (r < nu + 1) & ~done

    def round_(state):
        r, start, free, _, _ = state
        x = gauss_newton(h_fn, e_fn, start, free, nu + 2 * K)
        u = x[:nu]
        out = free[:nu] & ((u < 0.0) | (u > 1.0))
        free = free.at[:nu].set(free[:nu] & ~out)
        start = start.at[:nu].set(jnp.where(out, jnp.clip(u, 0.0, 1.0), start[:nu]))
        return r + 1, start, free, x, ~jnp.any(out)

    _, _, _, x, in_bounds = jax.lax.while_loop(cond, round_, (0, x0, free0, x0, jnp.asarray(False)))
    forces, Q, lo, hi, tip, rep, _ = evaluate(b, lay, x, obstacles, obstacle_idx, fmax, fcmax,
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


def start_layout(b, s, f, active, obstacle):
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
    inactive slot a plain split (:func:`masked_equalities`), so every start has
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
        start_layout(b, starts["contact_sigma"][i], starts["contact_force"][i],
                      starts["contact_active"][i], starts["contact_obstacle"][i])
        for i in range(S)
    ]  # fmt: skip
    modules, c, f, active, obstacle = (np.stack([r[k] for r in rows]) for k in range(5))
    lays = [structure(M, layout(m)) for m in modules]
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
    return finish(b, modules, x, problem.obstacles, idx, fmax, fcmax, res, in_bounds)

"""Plans and statics of the contact-adapted model from a shape of the global model, warm solves
from a previous answer, and the verdict's inputs (:class:`Refined`).

- :func:`refine_plan` starts from a plan of the global model (whose curvature each piece
  represents exactly at the start) and moves forces, contacts and shape until the adapted
  model's tip is on the target, the least change that does it (a small proximal term);
- :func:`refine_statics` keeps the forces and finds the adapted equilibrium from a statics
  solution of the global model, with its contacts;
- :func:`resolve`, :func:`statics_from` and :func:`judged` do the same from an answer of the
  adapted model itself (the replanner's warm starts).

Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..._compile import cache as _cache
from ...model import body, chain
from ...model.pieces import Pieces, layout, merged_modes, structure
from ..shapes import min_gap
from .kernel import (
    compliance_kernel,
    configuration,
    equalities,
    evaluate,
    repulsions,
    run_program,
    sizes,
    solve_kernel,
    start_vector,
    unpack,
    vector,
)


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
        """The global modes and lengths nearest the pieces (:meth:`Pieces.global_q`)."""
        return self.pieces.global_q(b)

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


def contact_inputs(contacts):
    """Sorted (modules, c, f [N], obstacle) from (module, sigma, force, obstacle) tuples."""
    contacts = sorted(contacts, key=lambda k: (k[0], k[1]))
    modules = layout([k[0] for k in contacts])
    c = np.asarray([k[1] for k in contacts], dtype=np.float64)
    f = np.asarray([k[2] for k in contacts], dtype=np.float64)
    idx = np.asarray([k[3] for k in contacts], dtype=np.int32)
    return modules, c, f, idx


def finish(b, modules, x, obstacles, idx, fmax, fcmax, residual, in_bounds) -> Refined:
    M = body.n_modules(b)
    lay = structure(M, modules)
    forces, Q, lo, hi, tip, rep, g = (
        np.asarray(v) for v in run_program(evaluate, b, lay, x, obstacles, idx, fmax, fcmax)
    )
    x = np.asarray(x)
    c = unpack(b, lay, x)[1]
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
    lay = structure(body.n_modules(b), layout([0] * K))
    M, K, n, P = sizes(b, lay)
    f64 = jnp.float64
    x = jax.ShapeDtypeStruct((2 * M + 3 * K + P * n,), f64)
    idx = jax.ShapeDtypeStruct((K,), jnp.int32)
    fmax, fcmax = jax.ShapeDtypeStruct((M,), f64), jax.ShapeDtypeStruct((), f64)
    pose = jax.ShapeDtypeStruct((3,), f64)
    free = jax.ShapeDtypeStruct(x.shape, jnp.bool_)
    kernel = (b, lay, x, free, problem.obstacles, idx, pose, pose, fmax, fcmax)
    _cache.prefetch(solve_kernel, kernel, {})
    _cache.prefetch(evaluate, (b, lay, x, problem.obstacles, idx, fmax, fcmax), {})


def refine_plan(problem, Q_global, forces, contacts) -> Refined:
    """The adapted plan nearest a plan of the global model (module docstring).

    ``contacts``: the plan's active contacts as (module, sigma, force [N], obstacle). Forces
    that leave [0, force_max] are held at the bound and the solve is repeated (at most 2 M
    times), so the answer keeps the actuators' limits; ``in_bounds`` says whether it does.
    """
    b = problem.segment
    M = body.n_modules(b)
    modules, c, f, idx = contact_inputs(contacts)
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    lay = structure(M, modules)
    x0 = _cache.call(start_vector, b, lay, Q_global, forces, c, f, fmax, fcmax)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    x, res, in_bounds = resolve(
        b, modules, x0, problem.obstacles, idx, problem.target, weights, fmax, fcmax
    )
    return finish(b, modules, x, problem.obstacles, idx, fmax, fcmax, res, in_bounds)


def _statics_bounds(b):
    """(fmax (M,), fcmax) of a statics solve: the forces unscaled, the contact forces in EI/L0^2."""
    fcmax = np.asarray(body.stiffness_scale(b) / body.length_scale(b) ** 2, dtype=np.float64)
    return np.ones(body.n_modules(b)), fcmax


def refine_statics(b, forces, obstacles, Q_global, contacts) -> Refined:
    """The adapted equilibrium under fixed ``forces`` (M, 2) [N], from a global-model
    equilibrium ``Q_global`` with its active ``contacts`` (module, sigma, force [N], obstacle)."""
    M = body.n_modules(b)
    modules, c, f, idx = contact_inputs(contacts)
    fmax, fcmax = _statics_bounds(b)
    lay = structure(M, modules)
    F = np.asarray(forces, np.float64)
    x0 = _cache.call(start_vector, b, lay, Q_global, F, c, f, fmax, fcmax)
    free = np.arange(x0.shape[0]) >= 2 * M
    zero = np.zeros(3)
    x, res, _ = run_program(solve_kernel, b, lay, x0, free, obstacles, idx, zero, zero, fmax, fcmax)
    return finish(b, modules, x, obstacles, idx, fmax, fcmax, res, True)


def drop_breaks(b, modules, x, keep):
    """(modules, x) with only the breaks where ``keep`` (K,) is True: the pieces on either side
    of each dropped break become one, with the modes nearest the two pieces' curvature (an L2
    projection on the merged arc; curvature times module length is kept). Forces, the kept
    breaks' c, f and mu are kept. Numpy."""
    M = body.n_modules(b)
    lay = structure(M, modules)
    u, c, f, alpha, mu = unpack(b, lay, np.asarray(x))
    keep = np.asarray(keep, bool)
    kept = tuple(m for m, k in zip(modules, keep, strict=True) if k)
    new_alpha = merged_modes(M, modules, c, alpha, kept, c[keep])
    x_new = np.concatenate([u, c[keep], f[keep], new_alpha.ravel(), mu[keep]])
    return kept, x_new


def bound_rounds(n_forces: int, x0, solve):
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
    lay = structure(body.n_modules(b), modules)
    run = run_program if run is None else run

    def solve(start, free):
        x, res, _ = run(
            solve_kernel, b, lay, start, free, obstacles, obstacle_idx, target, weights,
            fmax, fcmax,
        )  # fmt: skip
        return np.asarray(x), float(res)

    return bound_rounds(2 * body.n_modules(b), x0, solve)


def statics_from(b, modules, x_start, u, obstacles, obstacle_idx, fmax, fcmax, run=None):
    """The adapted statics of the scaled forces ``u`` (2 M,) (forces / fmax), warm from
    ``x_start`` (a previous answer of this layout, its breaks as the contacts): the kernel
    with the forces held and no objective, as :func:`refine_statics` runs it, but from the
    pieces rather than from global modes. ``run`` as in :func:`resolve`. Returns (x,
    residual), numpy."""
    M = body.n_modules(b)
    run = run_program if run is None else run
    lay = structure(M, modules)
    x0 = np.array(x_start, dtype=np.float64)
    x0[: 2 * M] = u
    free = np.arange(x0.shape[0]) >= 2 * M
    zero = np.zeros(3)
    x, res, _ = run(
        solve_kernel, b, lay, x0, free, obstacles, obstacle_idx, zero, zero, fmax, fcmax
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
    forces, arm, Q, s, f_N, (lo, hi) = configuration(b, lay, x, fmax, fcmax)
    frames = chain._frames(arm, Q)
    rep = repulsions(arm, Q, frames, s, f_N, obstacle_idx, obstacles)

    def rows(y):
        return equalities(
            jnp.concatenate([x_statics[:nu], y]), b, lay, obstacles, obstacle_idx, fmax, fcmax
        )

    sign, logdet = jnp.linalg.slogdet(jax.jacfwd(rows)(x_statics[nu:]))
    _, arm_s, Q_s, _, _, _ = configuration(b, lay, x_statics, fmax, fcmax)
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
    lay = structure(M, modules)
    args = (b, lay, x, x_statics, obstacles, obstacle_idx, fmax, fcmax)
    run = run_program if run is None else run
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
    lay = structure(body.n_modules(b), modules)
    args = (b, lay, Q_global, forces, np.asarray(c), np.asarray(f_N), fmax, fcmax)
    return np.asarray(_cache.call(start_vector, *args))


def compliance_of(b, ref: Refined, obstacles) -> np.ndarray:
    """The tip compliance (3, 3) [m/N, m/(N m); rad/N, rad/(N m)] of the adapted statics
    ``ref`` (:func:`refine_statics`) with its contacts held (:func:`compliance_kernel`). The
    equilibrium is solved once more from ``ref`` to recover its continuity multipliers."""
    M, K = body.n_modules(b), len(ref.contact_module)
    modules = layout(ref.contact_module)
    idx = np.asarray(ref.contact_obstacle, dtype=np.int32)
    fmax, fcmax = _statics_bounds(b)
    x0 = vector(ref.forces, ref.contact_sigma, ref.contact_force, ref.pieces.alpha,
                np.zeros(K), fmax, fcmax)  # fmt: skip
    x, _ = statics_from(b, modules, x0, x0[: 2 * M], obstacles, idx, fmax, fcmax)
    lay = structure(M, modules)
    return np.asarray(run_program(compliance_kernel, b, lay, x, obstacles, idx, fmax, fcmax))

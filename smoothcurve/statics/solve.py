"""Forward contact statics (issue 5): the equilibrium of given actuator forces among obstacles.

Default model (``segment.follower_force`` False). The actuation and the point loads are
conservative, so a stable equilibrium is a local minimum of the total potential

    Pi(alpha) = V(alpha, L) - M_a alpha_1 - sum_j F_j . P(sigma_j)     (dead loads F_j)

with the length fixed by the length condition L = L0 + N_a / k_axial, subject to the gap
g >= 0 of every obstacle along the backbone. It is solved in two stages inside one jitted kernel:

1. ``solve_constrained`` (PHR augmented Lagrangian, BFGS inner) minimises Pi / (EI/L0) with
   g >= 0 at ``n_check`` check points per obstacle. The multipliers of the active check points
   give the contact forces approximately, at the check points.
2. Newton on the exact contact KKT system with the contact location as an unknown. Each obstacle
   has one contact slot, active when its stage-1 multipliers are positive; an active slot adds
   its signed normal force f_k and arc fraction c_k to the unknowns and the equations g(c_k) = 0
   and dg/dsigma(c_k) = 0 (tangency: the contact is a gap minimum) to the equilibrium rows.
   Inactive slots are pinned at f_k = 0. The result satisfies
   ``equilibrium_residual(seg, q, forces, contacts=(c, f))`` to rounding.

The answer is then checked along the whole backbone (the exact non-penetration check of
``min_gap``: 1001 samples, then each obstacle's lowest local minima refined), for repulsion
(the force pushes
the backbone away from its obstacle) and for stability: the Hessian of the Lagrangian
Pi - sum lambda_k G_k, G_k(alpha) = min_sigma g_k, restricted to the tangent space of the
active contacts, must be positive definite.

Follower variant (``segment.follower_force`` True): the tip follower force is not conservative;
without obstacles the static residual is solved by Newton with load continuation and "stable"
means no divergence instability (every eigenvalue of -dr/dalpha has a positive real part;
flutter is not detected by a static analysis). Among obstacles the follower case is solved in
residual form by a primal active-set loop in Python along the loading path (loads grown from 0 in
16 steps; at each, Newton on equilibrium + gap = 0 + tangency for the active contacts, then
contacts added where the dense backbone penetrates and dropped where they pull). That path is
jitted per Newton solve but not as a whole, so it is not batched; its stability is not assessed.

Batched sweeps: the kernel ``_statics_kernel(seg, forces, obstacles, load_sigma, load,
alpha0, n_check)`` is pure JAX (``n_check`` static) and vmaps over ``forces`` and ``alpha0``:
``jax.jit(jax.vmap(_statics_kernel, in_axes=(None, 0, None, None, None, 0, None)),
static_argnums=6)``; :func:`solve_statics_batch` wraps that (``vectorize=True``) and a
``lax.map`` over the same kernel (the default, faster on CPU when members differ).
"""

from __future__ import annotations

import dataclasses
import enum
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import device_array, jit, quick
from .._core.tolerances import Tolerances
from .._core.validate import check_q, is_concrete
from ..contact.shapes import (
    Obstacles,
    check_base_outside,
    check_resolvable,
    gap_of,
    gaps,
    min_gap,
    normal_of,
)
from ..model import body, chain
from ..model.energy import _normal, as_loads
from ..model.segment import Segment
from ..solver import SolverOptions, solve_constrained, status_message
from .describe import body_json, shape_json

TOL = Tolerances()  # the verdicts' tolerances, shared with the planner (in the problem's units)
NEWTON_ITERS = 40
FOLLOWER_STEPS = 8
OBJ_SCALE = 1.0
TRUST_BOX = 0.05  # rad: stage-1 box around the iterate, so the search cannot tunnel
MAX_ROUNDS = 150
MAX_STEP = 0.5  # largest Newton step entry (scaled unknowns)
STATICS_OPTIONS = SolverOptions(max_steps=30, max_inner_steps=200)
ACTIVE_SET_MARGIN = 1e-6  # L0 (a gap) and EI/L0^2 (a force): closer than this to a change of
# the active set, a solution is flagged near_active_set_change


class StaticsStatus(enum.IntEnum):
    """Outcome of :func:`solve_statics`."""

    SOLVED = 0
    NOT_CONVERGED = 1
    PENETRATION = 2
    CONTACT_INVALID = 3
    NONFINITE = 4

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    StaticsStatus.SOLVED: "solved: equilibrium, non-penetration and repulsion hold",
    StaticsStatus.NOT_CONVERGED: "the equilibrium/contact Newton did not converge (residual "
    "above tolerance); a contact at the tip end, or a poor initial guess, can cause this",
    StaticsStatus.PENETRATION: "the backbone penetrates an obstacle on the dense check "
    "(a contact between check points was missed; raise n_check)",
    StaticsStatus.CONTACT_INVALID: "a contact force pulls the backbone towards its obstacle "
    "(repulsion violated: wrong active set)",
    StaticsStatus.NONFINITE: "the solve produced NaN or infinity",
}


@dataclasses.dataclass(frozen=True)
class StaticsSolution:
    """An equilibrium found by :func:`solve_statics` (a pytree: it can leave ``jit`` and
    ``vmap``, and its arrays carry derivatives, see :func:`solve_statics`).

    Attributes:
        q: [alpha_1 .. alpha_n, L], or an arm's Q (M, n + 1).
        tip_pose: [x (m), y (m), heading (rad)].
        contact_sigma: (K,) contact location per obstacle: arc fraction sigma of a segment,
            arm coordinate s in [0, M] of an arm (meaningful where ``contact_active``).
        contact_force: (K,) signed normal force [N] per obstacle, f [sin phi, -cos phi] at
            ``contact_sigma``; 0 where the obstacle is not touched.
        contact_active: (K,) whether each obstacle is touched.
        status_code: the :class:`StaticsStatus` as an integer (``status`` gives the enum).
        min_gap: smallest dense gap [m] (+inf without obstacles).
        min_eigenvalue: smallest eigenvalue of the reduced Hessian [N m] (real part of
            -dr/dalpha for the follower model).
        equilibrium_residual: max |r| [N m]; length_residual: |L - L0 - N_a/k_axial| [m].
        contacts_are_minima: every active contact is a strict minimum of its gap.
        near_active_set_change: an active contact carries almost no force, or an obstacle
            not touched is almost touched (``ACTIVE_SET_MARGIN``): the derivatives hold for
            this active set only, and jump where it changes.
        stage1_code: the first stage's solver result code (0 when it succeeded).
        follower: the follower-force model (static).
    """

    q: jax.Array
    tip_pose: jax.Array
    contact_sigma: jax.Array
    contact_force: jax.Array
    contact_active: jax.Array
    status_code: jax.Array
    min_gap: jax.Array
    min_eigenvalue: jax.Array
    equilibrium_residual: jax.Array
    length_residual: jax.Array
    contacts_are_minima: jax.Array
    near_active_set_change: jax.Array
    stage1_code: jax.Array
    follower: bool = False

    def _concrete(self, what: str):
        if not is_concrete((self.status_code, self.contact_active)):
            raise TypeError(
                f"StaticsSolution.{what} needs concrete values; inside jit, vmap or grad use "
                "the array fields (status_code, contact_active, contact_sigma, contact_force)"
            )

    @property
    def status(self):
        """The :class:`StaticsStatus` (the integer array ``status_code`` when traced)."""
        if not is_concrete(self.status_code):
            return self.status_code
        return StaticsStatus(int(self.status_code))

    @property
    def stable(self):
        """Solved, a strict local minimum, every contact a strict gap minimum."""
        ok = (self.status_code == 0) & (self.min_eigenvalue > 0) & self.contacts_are_minima
        return bool(ok) if is_concrete(ok) else ok

    @property
    def reason(self) -> str:
        """Why the equilibrium is not stable, or why the status is not SOLVED ("" otherwise)."""
        self._concrete("reason")
        return _reason(self)

    @property
    def contacts(self) -> list:
        """The active contacts as (s, f [N], obstacle index)."""
        self._concrete("contacts")
        s, f = np.asarray(self.contact_sigma), np.asarray(self.contact_force)
        active = np.asarray(self.contact_active)
        return [(float(s[k]), float(f[k]), k) for k in range(active.shape[0]) if active[k]]

    @property
    def residuals(self) -> dict:
        """{"equilibrium": max |r| [N m], "length": |L - L0 - N_a/k_axial| [m]}."""
        return {"equilibrium": self.equilibrium_residual, "length": self.length_residual}

    @property
    def message(self) -> str:
        return self.status.message

    def to_dict(self, segment, forces) -> dict:
        return {
            "status": self.status.name.lower(),
            "message": self.message,
            **body_json(segment),
            **shape_json(segment, self.q, forces, self.contacts),
            "tip_pose": [float(v) for v in self.tip_pose],
            "stable": bool(self.stable),
            "reason": self.reason,
            "residuals": {k: float(v) for k, v in self.residuals.items()},
            "near_active_set_change": bool(self.near_active_set_change),
        }


jax.tree_util.register_dataclass(
    StaticsSolution,
    data_fields=[f.name for f in dataclasses.fields(StaticsSolution) if f.name != "follower"],
    meta_fields=["follower"],
)


# --- the kernel (pure JAX) ------------------------------------------------------------------


def _q_of(seg, forces, alpha):
    """q (or an arm's Q) of the flat modes, the lengths fixed by the length condition."""
    return body.assemble(seg, alpha, body.lengths(seg, forces))


def _total_potential(alpha, p):
    """Pi / (EI / L0) with L fixed by the length condition."""
    seg, forces, _, ls, lf, _ = p
    q = _q_of(seg, forces, alpha)
    work = jnp.dot(body.actuator_moments(seg, forces), alpha[body.turn_index(seg)])
    work = work + jnp.sum(jax.vmap(lambda s, f: jnp.dot(f, body.point(seg, q, s)))(ls, lf))
    return (body.potential_energy(seg, q) - work) / body.moment_scale(seg) * OBJ_SCALE


def _neg_check_gaps(alpha, p):
    """-g / L0 at the check points, shape (n_check * k,), check-point major."""
    seg, forces, obs, _, _, sig = p
    pts = body.points(seg, _q_of(seg, forces, alpha), sig)
    return -jax.vmap(lambda pt: gaps(obs, pt))(pts).ravel() / body.length_scale(seg)


def _gap_at(seg, q, obs, k, s):
    return gap_of(obs, k, body.point(seg, q, s))


def _repulsion(seg, q, obs, k, s, f):
    """lambda = F . n_out [N]: the contact force at s along obstacle k's outward normal."""
    n_out = normal_of(obs, k, body.point(seg, q, s))
    return f * jnp.dot(_normal(body.heading(seg, q, s)), n_out)


def _force_unit(seg):
    """EI / L0^2 [N]: the contact forces in the Newton unknowns are in this unit, so that its
    step limit, and every verdict, is the same at any size of the arm."""
    return body.stiffness_scale(seg) / body.length_scale(seg) ** 2


def _kkt_residual(x, seg, forces, obs, ls, lf, active, s_pin):
    """x = [alpha (n), f / (EI/L0^2) (K), sigma (K)]."""
    n, K = body.n_alpha(seg), obs.radii.shape[0]
    alpha, f, s = x[:n], x[n : n + K], x[n + K :]
    q = _q_of(seg, forces, alpha)
    fe = jnp.where(active, f * _force_unit(seg), 0.0)
    r = body.equilibrium_residual(seg, q, forces, s, fe, ls, lf) / body.moment_scale(seg)
    if K == 0:
        return r
    ks = jnp.arange(K)
    g = jax.vmap(lambda k, sk: _gap_at(seg, q, obs, k, sk))(ks, s)
    dg = jax.vmap(jax.grad(lambda sk, k: _gap_at(seg, q, obs, k, sk)))(s, ks)
    scale = body.length_scale(seg)
    r_g = jnp.where(active, g / scale, f)
    r_t = jnp.where(active, dg / scale, s - s_pin)
    return jnp.concatenate([r, r_g, r_t])


def _newton(res, x0, clip_lo, clip_hi, iters=NEWTON_ITERS):
    def body(_, x):
        step = jnp.linalg.solve(jax.jacfwd(res)(x), res(x))
        step = step * jnp.minimum(1.0, MAX_STEP / jnp.max(jnp.abs(step)))
        x_new = jnp.clip(x - step, clip_lo, clip_hi)
        return jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, x)

    return jax.lax.fori_loop(0, iters, body, x0)


def _stability(seg, forces, obs, ls, lf, alpha, f, s, active):
    """Smallest eigenvalue [N m] of the Lagrangian Hessian on the active contacts' tangent space,
    and whether every active contact is a strict gap minimum (g_ss > 0)."""
    n, K = body.n_alpha(seg), obs.radii.shape[0]
    scale = body.moment_scale(seg)
    H = jax.hessian(_total_potential)(alpha, (seg, forces, obs, ls, lf, None)) * scale / OBJ_SCALE
    if K == 0:
        return jnp.min(jnp.linalg.eigvalsh(H)), jnp.asarray(True)

    def one(k, sk, fk, act):
        def g(a, t):
            return _gap_at(seg, _q_of(seg, forces, a), obs, k, t)

        lam = _repulsion(seg, _q_of(seg, forces, alpha), obs, k, sk, fk)
        g_a = jax.grad(g, argnums=0)(alpha, sk)
        g_aa = jax.hessian(g, argnums=0)(alpha, sk)
        g_as = jax.jacfwd(jax.grad(g, argnums=0), argnums=1)(alpha, sk)
        g_ss = jax.grad(jax.grad(g, argnums=1), argnums=1)(alpha, sk)
        safe = jnp.where(g_ss > 0, g_ss, 1.0)
        hess_G = g_aa - jnp.outer(g_as, g_as) / safe
        w = jnp.where(act, 1.0, 0.0)
        return w * lam * hess_G, w * g_a, ~act | (g_ss > 0)

    lam_hess, A, minima = jax.vmap(one)(jnp.arange(K), s, f, active)
    H = H - jnp.sum(lam_hess, axis=0)
    P = jnp.eye(n) - jnp.linalg.pinv(A) @ A  # projector onto the null space of active rows
    shift = 1.0 + jnp.max(jnp.abs(H))
    Hr = P @ H @ P + shift * (jnp.eye(n) - P)
    return jnp.min(jnp.linalg.eigvalsh(0.5 * (Hr + Hr.T))), jnp.all(minima)


def _finish(seg, forces, obs, ls, lf, alpha, f, s, active, stage1_result):
    K = obs.radii.shape[0]
    L = body.lengths(seg, forces)
    q = body.assemble(seg, alpha, L)
    fe = jnp.where(active, f, 0.0)
    r = body.equilibrium_residual(seg, q, forces, s, fe, ls, lf)
    eq_res = jnp.max(jnp.abs(r))
    eq_tol = TOL.equilibrium * body.moment_scale(seg)
    if K:
        gap_min = min_gap(seg, q, obs, TOL.dense_points)[0]
        g_dense = jax.vmap(lambda pt: gaps(obs, pt))(body.grid_points(seg, q, 200))  # (m, K)
        near_touch = ~active & (
            jnp.min(g_dense, axis=0) < ACTIVE_SET_MARGIN * body.length_scale(seg)
        )
        near_release = active & (jnp.abs(fe) < ACTIVE_SET_MARGIN * _force_unit(seg))
        near = jnp.any(near_touch | near_release)
        lam = jax.vmap(lambda k, sk, fk: _repulsion(seg, q, obs, k, sk, fk))(jnp.arange(K), s, fe)
        repulsion_ok = jnp.all(lam >= -TOL.contact_force * _force_unit(seg))
        contact_gap = jax.vmap(lambda k, sk: _gap_at(seg, q, obs, k, sk))(jnp.arange(K), s)
        comp = jnp.max(jnp.abs(jnp.where(active, contact_gap * lam, 0.0)))
    else:
        gap_min = jnp.asarray(jnp.inf)
        repulsion_ok = jnp.asarray(True)
        comp = jnp.asarray(0.0)
        near = jnp.asarray(False)
    if seg.follower_force:

        def res_a(a):
            return body.equilibrium_residual(seg, body.assemble(seg, a, L), forces, s, fe, ls, lf)

        min_eig = jnp.min(jnp.real(jnp.linalg.eigvals(-jax.jacfwd(res_a)(alpha))))
        # with contacts the follower case is not assessed (NaN -> not stable, with a reason)
        min_eig = jnp.where(jnp.any(active), jnp.nan, min_eig)
        minima = jnp.asarray(True)
    else:
        min_eig, minima = _stability(seg, forces, obs, ls, lf, alpha, f, s, active)
    finite = jnp.all(jnp.isfinite(q)) & jnp.isfinite(eq_res) & jnp.all(jnp.isfinite(fe))
    status = jnp.where(
        ~finite, StaticsStatus.NONFINITE,
        jnp.where(eq_res > eq_tol, StaticsStatus.NOT_CONVERGED,
        jnp.where(gap_min < -TOL.penetration * body.length_scale(seg), StaticsStatus.PENETRATION,
        jnp.where(~repulsion_ok, StaticsStatus.CONTACT_INVALID,
                  StaticsStatus.SOLVED))))  # fmt: skip
    return dict(
        status=status,
        q=q,
        tip=body.tip_pose(seg, q),
        contact_sigma=s,
        contact_force=fe,
        active=active,
        equilibrium_residual=eq_res,
        length_residual=jnp.max(jnp.abs(L - body.lengths(seg, forces))),
        min_gap=gap_min,
        complementarity=comp,
        min_eigenvalue=min_eig,
        contacts_are_minima=minima,
        near_active_set_change=near,
        stage1_result=stage1_result,
    )


def _statics_kernel(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    """One forward statics solve, pure JAX (see the module docstring); returns a dict of arrays."""
    K = obstacles.radii.shape[0]
    L = body.lengths(seg, forces)
    empty_s = jnp.zeros((K,))
    if seg.follower_force:
        if K:
            raise NotImplementedError(
                "follower_force=True with obstacles is not implemented (the follower load is not "
                "conservative, so the contact problem needs the residual/complementarity form); "
                "use follower_force=False or no obstacles"
            )

        def res_t(a, t):
            return body.equilibrium_residual(
                seg, body.assemble(seg, a, L), t * forces, empty_s, empty_s, load_sigma, t * load
            ) / body.moment_scale(seg)

        def step(a, t):
            return _newton(lambda x: res_t(x, t), a, -jnp.inf, jnp.inf, 20), None

        ts = jnp.arange(1, FOLLOWER_STEPS + 1) / FOLLOWER_STEPS
        alpha, _ = jax.lax.scan(step, alpha0, ts)
        alpha = _newton(lambda x: res_t(x, 1.0), alpha, -jnp.inf, jnp.inf, 10)
        out = _finish(
            seg, forces, obstacles, load_sigma, load, alpha, empty_s, empty_s, empty_s > 0, 0
        )
        out["rounds"] = jnp.asarray(0)
        return out

    span = body.span(seg)
    sig = jnp.arange(1, span * n_check + 1) / n_check
    ks = jnp.arange(K)

    def witnesses(a, w):
        """Move each witness to the nearest local minimum of its obstacle's gap (1-D Newton)."""
        q = body.assemble(seg, a, L)

        def g(t, k):
            return _gap_at(seg, q, obstacles, k, t)

        def newton_1d(_, t):
            d1 = jax.vmap(jax.grad(g))(t, ks)
            d2 = jax.vmap(jax.grad(jax.grad(g)))(t, ks)
            step = jnp.where(d2 > 0, d1 / jnp.where(d2 > 0, d2, 1.0), jnp.sign(d1) * 0.02)
            return jnp.clip(t - jnp.clip(step, -0.05, 0.05), 0.0, span)

        return jax.lax.fori_loop(0, 12, newton_1d, w)

    def stage1(a, w):
        params = (seg, forces, obstacles, load_sigma, load, jnp.concatenate([sig, w]))
        return solve_constrained(
            _total_potential,
            a,
            params,
            ineq=_neg_check_gaps if K else None,
            lower=a - TRUST_BOX,
            upper=a + TRUST_BOX,
            options=STATICS_OPTIONS,
        )

    def cond(carry):
        _, _, k, again, _ = carry
        return again & (k < MAX_ROUNDS)

    def one_round(carry):
        a, w, k, _, _ = carry
        sol = stage1(a, w)
        w_new = witnesses(sol.x, w) if K else w
        at_box = jnp.any(jnp.abs(jnp.abs(sol.x - a) - TRUST_BOX) < 1e-6)
        moved = jnp.any(jnp.abs(w_new - w) > 1e-6) | jnp.any(jnp.abs(sol.x - a) > 1e-6)
        again = (at_box | moved) & jnp.all(jnp.isfinite(sol.x))
        return sol.x, w_new, k + 1, again, sol

    if K:
        q0 = body.assemble(seg, alpha0, L)
        g0 = jax.vmap(lambda pt: gaps(obstacles, pt))(body.points(seg, q0, sig))  # (n_check, K)
        w0 = witnesses(alpha0, sig[jnp.argmin(g0, axis=0)])
    else:
        w0 = empty_s
    sol0 = jax.tree_util.tree_map(
        lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(stage1, alpha0, w0)
    )
    alpha1, w, rounds, _, sol = jax.lax.while_loop(
        cond, one_round, (alpha0, w0, jnp.asarray(0), jnp.asarray(True), sol0)
    )
    if K:
        sig_all = jnp.concatenate([sig, w])
        q1 = body.assemble(seg, alpha1, L)
        # N per check point: the objective is Pi/(EI/L0) * OBJ_SCALE, the gaps g/L0
        mu = sol.multipliers.ineq.reshape(sig.shape[0] + K, K) * _force_unit(seg) / OBJ_SCALE
        pts = body.points(seg, q1, sig_all)
        n_out = jax.vmap(lambda pt: jax.vmap(lambda k: normal_of(obstacles, k, pt))(ks))(pts)
        f_vec = jnp.sum(mu[:, :, None] * n_out, axis=0)  # (K, 2) total force per obstacle
        active = jnp.sum(mu, axis=0) > 1e-8 * _force_unit(seg)
        s0 = jnp.where(active, w, 0.5 * span)
        normals = jax.vmap(lambda t: _normal(body.heading(seg, q1, t)))(s0)  # (K, 2)
        f0 = jnp.where(active, jnp.einsum("kd,kd->k", f_vec, normals), 0.0) / _force_unit(seg)
    else:
        active, s0, f0 = empty_s > 0, empty_s, empty_s
    out = _contact_newton(seg, forces, obstacles, load_sigma, load, alpha1, active, s0, f0)
    out["stage1_result"], out["rounds"] = sol.result, rounds
    return out


def _contact_newton(seg, forces, obstacles, load_sigma, load, alpha0, active, s0, f0):
    """Stage 2 and the verdicts: Newton on the contact KKT system for the active set ``active``
    (per obstacle), from the modes alpha0, contact locations s0 and forces f0 [EI/L0^2]."""
    n, K = body.n_alpha(seg), obstacles.radii.shape[0]
    x0 = jnp.concatenate([alpha0, f0, s0])
    lo = jnp.concatenate([jnp.full(n + K, -jnp.inf), jnp.zeros(K)])
    hi = jnp.concatenate([jnp.full(n + K, jnp.inf), jnp.full(K, body.span(seg))])

    def res(x):
        return _kkt_residual(x, seg, forces, obstacles, load_sigma, load, active, s0)

    x = _newton(res, x0, lo, hi)
    out = _finish(
        seg, forces, obstacles, load_sigma, load, x[:n], x[n : n + K] * _force_unit(seg),
        x[n + K :], active, 0,
    )  # fmt: skip
    out["rounds"] = jnp.asarray(0)
    return out


# XLA's full optimisation, not the quick options of the planner's small programs: they cut the
# compile by a third to a half, but a solve in contact takes about three times as long (a
# segment leaning on a peg: XLA 4.2 -> 2.5 s, a solve from its equilibrium 7.5 -> 21 ms,
# from the arc 34 -> 99 ms; benchmarks/statics_compile.py), and users call it in loops (a fit,
# a ramp): notebook 06's fit of 480 solves took 12 s longer (ad hoc, 2026-12-24).
_statics_jit = jit(_statics_kernel, static_argnums=6)
_statics_batch_jit = jit(
    jax.vmap(_statics_kernel, in_axes=(None, 0, None, None, None, 0, None)), static_argnums=6
)


def _statics_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    def one(fa):
        return _statics_kernel(seg, fa[0], obstacles, load_sigma, load, fa[1], n_check)

    return jax.lax.map(one, (forces, alpha0))


_statics_map_jit = jit(_statics_map, static_argnums=6)


# --- follower force among obstacles: residual form, active set along the loading path -------


@jit
def _kkt_newton(seg, forces, obs, ls, lf, x0, active, s_pin):
    n, K = seg.n_modes, obs.radii.shape[0]
    lo = jnp.concatenate([jnp.full(n + K, -jnp.inf), jnp.zeros(K)])
    hi = jnp.concatenate([jnp.full(n + K, jnp.inf), jnp.ones(K)])

    def res(x):
        return _kkt_residual(x, seg, forces, obs, ls, lf, active, s_pin)

    x = _newton(res, x0, lo, hi, 25)
    return x, jnp.max(jnp.abs(res(x)))


@jit
def _contact_state(seg, forces, obs, x, active, n_dense_sigma):
    """Per obstacle: smallest gap on the dense points, its sigma, and the repulsion lambda."""
    n, K = seg.n_modes, obs.radii.shape[0]
    q = _q_of(seg, forces, x[:n])
    g = jax.vmap(lambda pt: gaps(obs, pt))(body.points(seg, q, n_dense_sigma))  # (m, K)
    j = jnp.argmin(g, axis=0)
    f = jnp.where(active, x[n : n + K] * _force_unit(seg), 0.0)
    lam = jax.vmap(lambda k, sk, fk: _repulsion(seg, q, obs, k, sk, fk))(
        jnp.arange(K), x[n + K :], f
    )
    return jnp.min(g, axis=0), n_dense_sigma[j], lam


_finish_jit = jit(_finish)


def _follower_contact(seg, forces, obs, ls, lf, alpha0, n_check, steps=FOLLOWER_STEPS * 2):
    """Follower force with obstacles: the loads grow from 0 to their values in ``steps``; at each
    step Newton solves equilibrium + contact (gap = 0, tangency) for the current active set, then
    contacts are added where the backbone penetrates and dropped where they pull (a primal
    active-set method; the equilibrium found is the one on this loading path)."""
    n, K = seg.n_modes, obs.count
    dense = jnp.linspace(0.0, 1.0, max(4 * n_check, 201))
    tol = TOL.penetration * float(seg.L0)
    x = jnp.concatenate([alpha0 * 0.0, jnp.zeros(K), jnp.full(K, 0.5)])
    active = np.zeros(K, bool)
    res = np.inf
    for t in np.arange(1, steps + 1) / steps:
        for _ in range(2 * K + 3):
            s_pin = x[n + K :]
            x, res = _kkt_newton(seg, t * forces, obs, ls, t * lf, x, jnp.asarray(active), s_pin)
            gmin, smin, lam = map(
                np.asarray, _contact_state(seg, t * forces, obs, x, active, dense)
            )
            x = np.asarray(x).copy()
            changed = False
            for k in range(K):
                if not active[k] and gmin[k] < -tol:
                    active[k], x[n + K + k], x[n + k], changed = True, smin[k], 0.0, True
                elif active[k] and lam[k] < 0:
                    active[k], x[n + k], changed = False, 0.0, True
            x = jnp.asarray(x)
            if not changed:
                break
    out = _finish_jit(
        seg, forces, obs, ls, lf, x[:n], x[n : n + K] * _force_unit(seg), x[n + K :],
        jnp.asarray(active), 0,
    )  # fmt: skip
    out = dict(out)
    out["rounds"] = jnp.asarray(0)
    return out


# --- derivatives: implicit, through the equilibrium with its active contact set ---------------


DIFFERENTIABLE = ("q", "tip", "contact_force", "contact_sigma")  # outputs with derivatives


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _solve(treedef, n_check, leaves):
    """The kernel's output with implicit derivatives (see :func:`solve_statics`); ``leaves``
    are those of (segment, forces, obstacles, load_sigma, load, alpha0) (flat, so that no
    tangent is ever built as a Segment, whose checks would refuse a zero tangent).

    The derivative rule calls the compiled kernel on the primal values, and differentiates
    only the KKT system at its answer (:func:`_implicit_tangents`), so that ``jacfwd``,
    ``jacrev`` and ``grad`` called outside ``jit`` reuse the kernel's compiled program.
    """
    return dict(_statics_jit(*jax.tree.unflatten(treedef, leaves), n_check))


@_solve.defjvp
def _solve_jvp(treedef, n_check, primals, tangents):
    (leaves,), (d_leaves,) = primals, tangents
    out = _solve(treedef, n_check, leaves)
    d_diff = _implicit_tangents_jit(out, leaves, d_leaves, treedef)
    d_out = {}
    for k, v in out.items():
        if k in DIFFERENTIABLE:
            d_out[k] = d_diff[k]
        elif jnp.issubdtype(v.dtype, jnp.inexact):
            d_out[k] = jnp.zeros_like(v)
        else:
            d_out[k] = np.zeros(v.shape, dtype=jax.dtypes.float0)
    return out, d_out


def _kkt_unknowns(seg, out):
    """The unknowns x = [alpha, f / (EI/L0^2), sigma] of ``_kkt_residual`` at a solution."""
    f = out["contact_force"] / _force_unit(seg)
    return jnp.concatenate([body.alpha_of(seg, out["q"]), f, out["contact_sigma"]])


def _implicit_tangents(out, leaves, d_leaves, treedef):
    """Tangents of q, the tip pose and the contacts: the implicit function theorem on the
    KKT system ``_kkt_residual(x, *theta, active, sigma) = 0`` of the answer's active set,
    x = [alpha, f / (EI/L0^2), sigma]: dx = -(dR/dx)^-1 (dR/dtheta) dtheta."""
    theta = jax.tree.unflatten(treedef, leaves)[:5]  # (the start alpha0 has no influence)
    dtheta = jax.tree.unflatten(treedef, d_leaves)[:5]
    seg = theta[0]
    n, K = body.n_alpha(seg), theta[2].radii.shape[0]
    active, s_star = out["active"], out["contact_sigma"]
    x = _kkt_unknowns(seg, out)

    def res(x_, th):
        return _kkt_residual(x_, *th, active, s_star)

    _, r_dot = jax.jvp(lambda th: res(x, th), (theta,), (dtheta,))
    dx = -jnp.linalg.solve(jax.jacfwd(res)(x, theta), r_dot)

    def outputs(x_, th):
        seg_, forces = th[0], th[1]
        q = _q_of(seg_, forces, x_[:n])
        return {
            "q": q,
            "tip": body.tip_pose(seg_, q),
            "contact_force": jnp.where(active, x_[n : n + K] * _force_unit(seg_), 0.0),
            "contact_sigma": jnp.where(active, x_[n + K :], s_star),
        }

    return jax.jvp(outputs, (x, theta), (dx, dtheta))[1]


_implicit_tangents_jit = jit(quick(_implicit_tangents), static_argnums=3)


def _traced_inputs(segment, forces, obstacles, loads, q0):
    """:func:`_check_inputs` for traced input: shapes only (values are not known)."""
    segment = body.check_body(segment)
    shape = body.force_shape(segment)
    forces = jnp.asarray(forces, dtype=float)
    if body.is_arm(segment) and forces.shape == (2 * segment.M,):
        forces = forces.reshape(shape)
    if forces.shape != shape:
        raise ValueError(f"forces must be (N_a1, N_a2) in N per module, shape {shape}, got "
                         f"{forces.shape}")  # fmt: skip
    if not isinstance(obstacles, Obstacles):
        if is_concrete(obstacles):
            obstacles = Obstacles.from_list(obstacles)
        else:
            raise TypeError("traced obstacles must be given as an Obstacles pytree")
    if body.is_arm(segment):
        ls, lf = chain._as_points(segment, loads, "loads", 2)
    else:
        ls, lf = as_loads(loads)
    if q0 is None:
        alpha0 = _arc_modes(segment, forces)
    else:
        alpha0 = body.alpha_of(segment, jnp.asarray(q0, dtype=float).reshape(
            (segment.M, -1) if body.is_arm(segment) else (-1,)))  # fmt: skip
    return forces, obstacles, ls, lf, alpha0


# --- public API ---------------------------------------------------------------------------------


def _check_inputs(segment, forces, obstacles, loads, q0, n_check, batched=False):
    segment = body.check_body(segment)
    forces = np.asarray(forces, dtype=float)
    shape = body.force_shape(segment)
    flat_ndim = 2 if batched else 1
    if body.is_arm(segment) and forces.ndim == flat_ndim and forces.shape[-1] == 2 * segment.M:
        forces = forces.reshape(forces.shape[:-1] + shape)  # flat (N_a1, N_a2) per module
    want = (
        forces.ndim == len(shape) + 1 and forces.shape[1:] == shape
        if batched
        else (forces.shape == shape)
    )
    if not want:
        expect = f"(b, {', '.join(map(str, shape))})" if batched else str(shape)
        raise ValueError(
            f"forces must be (N_a1, N_a2) in N per module, shape {expect}, got {forces.shape}"
        )
    if not np.all(np.isfinite(forces)):
        raise ValueError(f"forces must be finite, got {forces!r}")
    if np.any(forces < 0):
        raise ValueError(f"actuator forces must be >= 0 N (extension actuators), got {forces!r}")
    if not isinstance(obstacles, Obstacles):
        obstacles = Obstacles.from_list(obstacles)
    check_base_outside(obstacles)
    check_resolvable(obstacles, float(body.length_scale(segment)))
    if segment.follower_force and obstacles.count and batched:
        raise NotImplementedError(
            "follower_force=True with obstacles is not batched (it is solved by a Python "
            "active-set loop along the loading path); call solve_statics for each force"
        )
    if not isinstance(n_check, int) or isinstance(n_check, bool) or n_check < 2:
        raise ValueError(f"n_check must be an integer >= 2, got {n_check!r}")
    if body.is_arm(segment):
        ls, lf = chain._as_points(segment, loads, "loads", 2)
    else:
        ls, lf = as_loads(loads)
    many = forces.reshape((-1,) + shape)
    if q0 is None:
        alpha0 = np.asarray(_arc_modes_many(segment, jnp.asarray(many)))
        alpha0 = alpha0 if batched else alpha0[0]
    else:
        q0 = np.asarray(q0, dtype=float)
        check = chain.check_Q if body.is_arm(segment) else check_q
        if batched and q0.ndim == len(shape) + 1:  # one guess per member: (b, n+1) or (b, M, n+1)
            if q0.shape[0] != forces.shape[0]:
                raise ValueError(
                    f"q0 holds {q0.shape[0]} guesses for {forces.shape[0]} forces: give one "
                    "guess for all, or one per row of forces"
                )
            alpha0 = np.stack([body.alpha_of(segment, np.asarray(check(segment, qi))) for qi in q0])
        else:
            alpha0 = body.alpha_of(segment, np.asarray(check(segment, q0)))
            if batched:
                alpha0 = np.broadcast_to(alpha0, (forces.shape[0], alpha0.shape[0]))
    return device_array(forces), obstacles, ls, lf, device_array(alpha0)


def _arc_modes(seg, forces):
    """The contact-free equilibrium: each module an arc of angle M_a,j L_j / EI_j (flat modes)."""
    turns = body.actuator_moments(seg, forces) * body.lengths(seg, forces) / seg.EI
    return jnp.zeros(body.n_alpha(seg)).at[body.turn_index(seg)].set(jnp.ravel(turns))


_arc_modes_many = jit(jax.vmap(_arc_modes, in_axes=(None, 0)))  # one call for a batch


def _reason(sol: StaticsSolution) -> str:
    status = sol.status
    min_eig = float(sol.min_eigenvalue)
    if status != StaticsStatus.SOLVED:
        reason = status.message
        code = int(sol.stage1_code)
        if code:
            reason += f" (stage 1: {status_message(code)})"
    elif np.isnan(min_eig):
        reason = "stability of a follower-force equilibrium in contact is not assessed"
    elif not bool(sol.contacts_are_minima):
        reason = "a contact point is not a strict minimum of its gap along the backbone"
    elif min_eig <= 0 and sol.follower:
        reason = (
            f"-dr/dalpha has an eigenvalue with real part {min_eig:.3g} N m <= 0: divergence "
            "instability under the follower force"
        )
    elif min_eig <= 0:
        reason = (
            f"the reduced Hessian has a non-positive eigenvalue {min_eig:.3g} N m: a saddle or "
            "maximum of the potential on the contact constraints (unstable, e.g. buckled)"
        )
    else:
        reason = ""
    return reason


def _solution(out, follower: bool) -> StaticsSolution:
    """The :class:`StaticsSolution` of a kernel's output dict (arrays as they are)."""
    near = out.get("near_active_set_change", np.zeros(np.shape(out["status"]), bool))
    return StaticsSolution(
        q=out["q"],
        tip_pose=out["tip"],
        contact_sigma=out["contact_sigma"],
        contact_force=out["contact_force"],
        contact_active=out["active"],
        status_code=out["status"],
        min_gap=out["min_gap"],
        min_eigenvalue=out["min_eigenvalue"],
        equilibrium_residual=out["equilibrium_residual"],
        length_residual=out["length_residual"],
        contacts_are_minima=out["contacts_are_minima"],
        near_active_set_change=near,
        stage1_code=out["stage1_result"],
        follower=follower,
    )


def _to_solution(out, i=None) -> StaticsSolution:
    """The concrete :class:`StaticsSolution` of a kernel's output (member ``i`` of a batch)."""
    follower = bool(out.get("follower", False))
    pick = (lambda a: np.asarray(a)) if i is None else (lambda a: np.asarray(a)[i])
    arrays = {k: pick(v) for k, v in out.items() if k != "follower"}
    return _solution(arrays, follower)


def solve_statics(
    segment: Segment, forces, obstacles=(), loads=None, q0=None, n_check: int = 40
) -> StaticsSolution:
    """The static equilibrium of actuator forces ``(N_a1, N_a2)`` [N] among circular obstacles.

    Args:
        segment: the :class:`Segment`.
        forces: (N_a1, N_a2) >= 0 [N].
        obstacles: an :class:`Obstacles` or a list accepted by ``Obstacles.from_list``; none of
            them may contain the base.
        loads: None or (sigma (p,), [Fx, Fy] (p, 2)): dead point loads [N].
        q0: initial guess [alpha_1 .. alpha_n, L] (its L is ignored: the length condition fixes
            L). Default: the contact-free arc. A local method: among obstacles, give a guess on
            the side of each obstacle the backbone should rest on.
        n_check: check points per obstacle in the first stage (the answer is checked densely).

    Returns:
        A :class:`StaticsSolution`. At most one contact per obstacle is located.

    Derivatives: the solution works under ``jit``, ``vmap``, ``grad``, ``jacfwd`` and
    ``jacrev`` with respect to the forces, the loads, the obstacles (an :class:`Obstacles`:
    centres and radii) and the module parameters (EI, k_axial, L0, d). They are implicit: the
    implicit function theorem on the equilibrium and contact conditions (``_kkt_residual``:
    equilibrium, gap = 0 and tangency at each active contact) at the solution, with its active
    contact set held; the solver's iterations are never differentiated. They are exact for
    that active set, and jump where a contact starts or releases: ``near_active_set_change``
    flags a solution within ``ACTIVE_SET_MARGIN`` of such a change. Input values are checked
    only when concrete, so a traced call is never refused for its values; the answer's
    ``status_code`` then says whether it solved. The follower model among obstacles is not
    traceable.
    """
    traced = not is_concrete((segment, forces, loads, q0)) or (
        isinstance(obstacles, Obstacles) and not is_concrete(obstacles)
    )
    if traced:
        if not isinstance(n_check, int) or isinstance(n_check, bool) or n_check < 2:
            raise ValueError(f"n_check must be an integer >= 2, got {n_check!r}")
        forces, obs, ls, lf, alpha0 = _traced_inputs(segment, forces, obstacles, loads, q0)
    else:
        forces, obs, ls, lf, alpha0 = _check_inputs(segment, forces, obstacles, loads, q0, n_check)
    if segment.follower_force and obs.count:
        if traced:
            raise NotImplementedError(
                "follower_force=True with obstacles is solved by a Python active-set loop and "
                "cannot be traced (jit, vmap, grad); use follower_force=False"
            )
        out = _follower_contact(segment, forces, obs, ls, lf, alpha0, n_check)
        out["follower"] = True
        return _to_solution(out)
    # float64 arrays (not weak Python floats) throughout: a concrete call, a traced one and a
    # derivative rule's primal call then share one compiled kernel
    segment, obs, ls, lf, alpha0 = jax.tree.map(
        lambda v: jnp.asarray(v, dtype=float), (segment, obs, ls, lf, alpha0)
    )
    if not traced:
        out = dict(_statics_jit(segment, forces, obs, ls, lf, alpha0, n_check))
        out["follower"] = segment.follower_force
        return _to_solution(out)
    leaves, treedef = jax.tree.flatten((segment, forces, obs, ls, lf, alpha0))
    out = _solve(treedef, n_check, leaves)
    return _solution(out, segment.follower_force)


def _compliance(seg, forces, obs, ls, lf, out):
    n = body.n_alpha(seg)
    active, s_star = out["active"], out["contact_sigma"]
    x = _kkt_unknowns(seg, out)

    def tip(a):
        return body.tip_pose(seg, _q_of(seg, forces, a))

    def res(x_, w):  # w = [Fx, Fy, Mz]: a dead force and a couple at the tip
        ls_w = jnp.concatenate([ls, jnp.full((1,), float(body.span(seg)))])
        lf_w = jnp.concatenate([lf, w[None, :2]])
        r = _kkt_residual(x_, seg, forces, obs, ls_w, lf_w, active, s_star)
        turn = jax.grad(lambda a: tip(a)[2])(x_[:n])  # d(tip heading)/d alpha
        return r.at[:n].add(w[2] * turn / body.moment_scale(seg))

    w0 = jnp.zeros(3)
    dx = -jnp.linalg.solve(jax.jacfwd(res)(x, w0), jax.jacfwd(res, argnums=1)(x, w0))
    return jax.jacfwd(tip)(x[:n]) @ dx[:n]


_compliance_jit = jit(quick(_compliance))
EQUILIBRIUM_MATCH = 1e-6  # L0 (lengths) and rad: how close Q must be to the statics from it


def compliance(segment, Q, forces, obstacles=(), loads=None, n_check: int = 40) -> np.ndarray:
    """The tip compliance d(tip pose)/d(tip wrench) at the equilibrium Q, its contacts held.

    The wrench is a dead force (Fx, Fy) [N] and a couple Mz [N m] at the tip; the pose is
    (x [m], y [m], heading [rad]). Row i, column j is d pose_i / d wrench_j: m/N and m/(N m)
    in the position rows, rad/N and rad/(N m) in the heading row. The contacts of Q stay
    active and slide along their obstacles (the contact force adjusts; the active set is
    held, see :func:`solve_statics`). For conservative loads the matrix is symmetric, and its
    inverse is the tip stiffness.

    Args:
        segment: a :class:`Segment` or :class:`Arm`.
        Q: an equilibrium of ``forces`` (say ``solve_statics(...).q``); it is solved again
            from Q, and refused when the statics does not stay there.
        forces, obstacles, loads, n_check: as in :func:`solve_statics`.
    """
    sol = solve_statics(segment, forces, obstacles, loads=loads, q0=Q, n_check=n_check)
    Q = np.asarray(Q, dtype=float)
    moved = float(np.max(np.abs(np.asarray(sol.q) - Q.reshape(np.shape(sol.q)))))
    scale = float(body.length_scale(segment))
    if sol.status != StaticsStatus.SOLVED:
        raise ValueError(f"Q is not an equilibrium of the forces: the statics fails, {sol.reason}")
    if moved > EQUILIBRIUM_MATCH * max(scale, 1.0):
        raise ValueError(
            f"Q is not an equilibrium of these forces: the statics from Q moves by {moved:.3g} "
            "(give Q = solve_statics(...).q)"
        )
    forces, obs, ls, lf, _ = _check_inputs(segment, forces, obstacles, loads, Q, n_check)
    out = {
        "q": jnp.asarray(sol.q),
        "active": jnp.asarray(sol.contact_active),
        "contact_sigma": jnp.asarray(sol.contact_sigma),
        "contact_force": jnp.asarray(sol.contact_force),
    }
    return np.asarray(_compliance_jit(segment, forces, obs, ls, lf, out))


def solve_statics_batch(
    segment: Segment,
    forces,
    obstacles=(),
    loads=None,
    q0=None,
    n_check: int = 40,
    vectorize: bool = False,
) -> list[StaticsSolution]:
    """:func:`solve_statics` for a batch of forces (b, 2) in one jitted call.

    ``q0`` is None (arcs), one guess for all ((n+1,); (M, n+1) for an arm), or one per member
    ((b, n+1); (b, M, n+1)). ``vectorize=False`` (default)
    runs the kernel over the batch with ``lax.map`` (sequential, one compile); ``True`` uses
    ``jax.vmap`` of the same kernel.

    Measured on 2 shared CPU cores with one obstacle: vmap is as fast as one solve when the
    members need the same number of stage-1 rounds (2 equal members: 0.04 s), but members that
    diverge cost far more (forces 40 and 60 N from one guess: 2.0 s; a sweep of 5: 12 s against
    0.6 s for five single solves), since the batched nested while loops and line searches run
    to the slowest member. On CPU use the default; vmap is for accelerators and similar members.
    """
    forces, obs, ls, lf, alpha0 = _check_inputs(
        segment, forces, obstacles, loads, q0, n_check, batched=True
    )
    kernel = _statics_batch_jit if vectorize else _statics_map_jit
    out = dict(kernel(segment, forces, obs, ls, lf, alpha0, n_check))
    out["follower"] = segment.follower_force
    return [_to_solution(out, i) for i in range(forces.shape[0])]

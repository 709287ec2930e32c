"""Coulomb friction at the contacts of the contact-adapted model: the law, its compiled kernels
and their view of an equilibrium (docs/friction.md).

A contact on obstacle k carries the force F = f_n n + f_t t on the backbone: n the backbone
normal towards the free side (the obstacle's outward normal, since an interior contact is
tangent), t the backbone's unit tangent, f_n >= 0 [N] and |f_t| <= mu_k f_n. f_t > 0 pushes the
backbone towards its tip. Over a load step the contact slips by

    delta = du - L_mean dsigma   [m],

du the distance the contact point travels along the obstacle's surface (along t), dsigma the
change of the contact's arc fraction on its module and L_mean the module's mean length over the
step: the material point in contact slides over the obstacle by delta, and a contact that rolls
has delta = 0. Stick: delta = 0, |f_t| <= mu f_n. Slip: f_t = -mu f_n sign(delta).

The kernel is :mod:`smoothcurve.contact.adapted`'s, with one more unknown per contact (f_t,
scaled like f) and one more equation per contact, chosen by its code: 0 stick (delta = 0),
+1 slip forwards (delta > 0, f_t = -mu f_n), -1 slip backwards (f_t = +mu f_n), 2 no friction
(f_t = 0: mu = 0, or the step in which the contact touches down). The stick/slip pattern, the
releases and the touchdowns of new contacts are found around it in Python, step by step along
the load path (:func:`smoothcurve.statics.friction.solve_frictional`).

This module holds the kernel (:func:`_equalities` and the programs that solve and report it),
the kernel's view of an equilibrium (:class:`Step`: its unknowns, codes and anchors, with a
contact dropped, inserted or anchored anew), the :class:`Context` that calls the kernels for
one body and its obstacles, and the kernels of the frictional plans
(:func:`smoothcurve.planning.friction.plan_schedule`).

Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import quick
from ..model import body, chain
from ..model import pieces as _pieces
from ..model.energy import backbone_normal
from . import adapted as _adapted
from .shapes import Obstacles, _refine, _rows, gap_of, gaps, min_gap, normal_of

# the kernel's codes (module docstring)
CODE_STICK, CODE_FORWARD, CODE_BACKWARD, CODE_FREE = 0, 1, -1, 2
N_DENSE = 257  # samples a piece in the dense gap check
RESIDUAL_TOL = 1e-10  # largest scaled equality residual of a solved step
# the compiled kernels, called with their leaves as they are: a load path calls them hundreds
# of times, and each call would otherwise put every input on the device afresh
PROGRAMS = _adapted.Programs()

# --- the kernel -----------------------------------------------------------------------------


def _contact_frame(b, lay, xb, fmax, fcmax, obstacles, idx):
    """Of x's base part: (forces, piece arm, Q, s, f_N [N], points (K, 2), headings (K,),
    repulsions f_n (K,) [N], each contact's module length (K,) [m], frames)."""
    forces, arm, Q, s, f_N, _ = _adapted.configuration(b, lay, xb, fmax, fcmax)
    frames = chain._frames(arm, Q)
    pts = jax.vmap(lambda si: chain._point(arm, Q, si, frames))(s)
    th = jax.vmap(lambda si: chain._heading(arm, Q, si, frames))(s)
    if s.shape[0]:
        n_out = jax.vmap(lambda k, p: normal_of(obstacles, k, p))(idx, pts)
        f_n = f_N * jnp.sum(jax.vmap(backbone_normal)(th) * n_out, axis=1)
    else:
        f_n = jnp.zeros((0,))
    L = jnp.atleast_1d(body.lengths(b, forces if body.is_arm(b) else forces[0]))
    owner, ends = lay
    return forces, arm, Q, s, f_N, pts, th, f_n, L[owner[ends]], frames


def _slip(pts, th, c, L, anchor):
    """delta [m] of each contact from its anchor (p (K, 2), heading (K,), c (K,), L (K,)): the
    travel along the mean of the two tangents (exact on a flat face, and on a circle the chord,
    which the arc exceeds by r dpsi^3 / 24) less the material arc travelled."""
    p0, th0, c0, L0 = anchor
    t = jnp.stack([jnp.cos(th) + jnp.cos(th0), jnp.sin(th) + jnp.sin(th0)], axis=1)
    t = t / jnp.linalg.norm(t, axis=1, keepdims=True)
    return jnp.sum(t * (pts - p0), axis=1) - 0.5 * (L + L0) * (c - c0)


def _sizes(b, lay, law):
    """(M, K interior contacts, T tip contacts (0 or 1), n, P) of a layout and its law."""
    M, K, n, P = _adapted.sizes(b, lay)
    return M, K, law["idx"].shape[0] - K, n, P


def _parts(x, K: int, T: int):
    """x = [the adapted model's unknowns, f_t / fcmax (K), tip [f_n, f_t] / fcmax (2 T)]."""
    nb = x.shape[0] - K - 2 * T
    return x[:nb], x[nb : nb + K], x[nb + K :]


def _obstacle_tangent(n_out, t_rod):
    """The obstacle's unit tangent (n_out turned by a quarter), oriented along t_rod."""
    t = jnp.stack([-n_out[1], n_out[0]])
    return jnp.where(jnp.dot(t, t_rod) >= 0.0, t, -t)


def _tip_frame(b, lay, xb, fmax, fcmax, obstacles, law, K: int, T: int):
    """Of a tip contact (T = 1): (point (T, 2) [m], heading (T,), outward normal (T, 2), the
    obstacle's tangent along the backbone (T, 2), gap (T,) [m])."""
    _, arm, Q, _, _, _ = _adapted.configuration(b, lay, xb, fmax, fcmax)
    tip = chain._tip_pose(arm, Q)
    k = law["idx"][K:]
    p = jnp.broadcast_to(tip[:2], (T, 2))
    n_out = jax.vmap(lambda kk: normal_of(obstacles, kk, tip[:2]))(k)
    t_rod = jnp.stack([jnp.cos(tip[2]), jnp.sin(tip[2])])
    t_obs = jax.vmap(lambda n: _obstacle_tangent(n, t_rod))(n_out)
    g = jax.vmap(lambda kk: gap_of(obstacles, kk, tip[:2]))(k)
    return p, jnp.broadcast_to(tip[2], (T,)), n_out, t_obs, g


def _law_rows(codes, mu, f_n, f_t, delta, fcmax, L0):
    """One row per contact: stick delta / L0 = 0, slip f_t + code mu f_n = 0, free f_t = 0."""
    slip_row = (f_t + jnp.where(codes == CODE_FREE, 0.0, codes * mu * f_n)) / fcmax
    return jnp.where(codes == CODE_STICK, delta / L0, slip_row)


def _equalities(x, b, lay, obstacles, fmax, fcmax, law):
    """The adapted model's equalities with each interior contact's tangential force f_t and a
    tip contact's force f_n n_out + f_t t_obs (T = 1), then one friction row per contact and
    a tip contact's gap (module docstring; ``law``: :meth:`Step.law`)."""
    M, K, T, n, P = _sizes(b, lay, law)
    xb, ft, tipv = _parts(x, K, T)
    ft, tipv = ft * fcmax, tipv * fcmax
    h = _adapted.equalities(xb, b, lay, obstacles, law["idx"][:K], fmax, fcmax)
    if not K + T:
        return h
    _, arm, Q, s, _, pts, th, f_n, L, frames = _contact_frame(
        b, lay, xb, fmax, fcmax, obstacles, law["idx"][:K]
    )
    tips = chain._tip_jacobians(arm, Q)

    def work(si, F):  # a point force's generalised force on every piece's modes [N m]
        J = chain._point_jacobian(arm, Q, si, frames, tips)
        return jnp.einsum("d,dmk->mk", F, J[:, :, :-1])

    where = s
    forces_t = jnp.stack([jnp.cos(th), jnp.sin(th)], axis=1) * ft[:, None]
    L0 = body.length_scale(b)
    delta = _slip(pts, th, xb[2 * M : 2 * M + K], L, law["anchor"])
    rows = [_law_rows(law["codes"][:K], law["mu"][:K], f_n, ft, delta, fcmax, L0)]
    if T:
        p, _, n_out, t_obs, g = _tip_frame(b, lay, xb, fmax, fcmax, obstacles, law, K, T)
        fn_tip, ft_tip = tipv[0::2], tipv[1::2]
        where = jnp.concatenate([s, jnp.full((T,), float(P))])
        forces_t = jnp.concatenate([forces_t, fn_tip[:, None] * n_out + ft_tip[:, None] * t_obs])
        delta = jnp.sum(t_obs * (p - law["tip_anchor"]), axis=1)
        rows += [g / L0, _law_rows(law["codes"][K:], law["mu"][K:], fn_tip, ft_tip, delta,
                                   fcmax, L0)]  # fmt: skip
    r_t = jnp.sum(jax.vmap(work)(where, forces_t), axis=0)
    h = h.at[: P * n].add(r_t.ravel() / body.moment_scale(b))
    return jnp.concatenate([h, *rows])


def _no_objective(x):
    return jnp.zeros((1,))


def _solve_kernel(b, lay, x0, free, obstacles, fmax, fcmax, law):
    """:mod:`~smoothcurve.contact.adapted`'s Gauss–Newton on the frictional equalities, the
    entries where ``free`` is False held. Returns (x, max |h|).

    Compiled with the package's full optimisation (not :func:`quick`), as is :func:`_report`:
    a load path runs both at every step, where the quick build runs several times slower."""
    M, K, _, _ = _adapted.sizes(b, lay)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, fmax, fcmax, law)  # noqa: E731
    x = _adapted.gauss_newton(h_fn, _no_objective, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x)), initial=0.0)


def _report(b, lay, x, obstacles, fmax, fcmax, law):
    """What a step is judged by, for one x: the forces, the pieces' Q and arcs, the tip, each
    contact's point, heading, f_n [N], f_t [N] and slip [m] from its anchor (interior contacts
    first, then a tip contact), each piece's smallest gap to each obstacle (refined) and the
    smallest of all with where it is (piece arm coordinate, obstacle)."""
    M, K, T, _, _ = _sizes(b, lay, law)
    xb, ft, tipv = _parts(x, K, T)
    forces, arm, Q, s, _, pts, th, f_n, L, _ = _contact_frame(
        b, lay, xb, fmax, fcmax, obstacles, law["idx"][:K]
    )
    _, _, _, _, _, (lo, hi) = _adapted.configuration(b, lay, xb, fmax, fcmax)
    slip = _slip(pts, th, xb[2 * M : 2 * M + K], L, law["anchor"])
    ft = ft * fcmax
    if T:
        p, th_t, _, t_obs, _ = _tip_frame(b, lay, xb, fmax, fcmax, obstacles, law, K, T)
        pts, th = jnp.concatenate([pts, p]), jnp.concatenate([th, th_t])
        f_n = jnp.concatenate([f_n, tipv[0::2] * fcmax])
        ft = jnp.concatenate([ft, tipv[1::2] * fcmax])
        slip = jnp.concatenate([slip, jnp.sum(t_obs * (p - law["tip_anchor"]), axis=1)])
    g, s_min, k_min = min_gap(arm, Q, obstacles, N_DENSE)
    P, frames = Q.shape[0], chain._frames(arm, Q)
    s_dense = (jnp.arange(P)[:, None] + jnp.linspace(0.0, 1.0, N_DENSE)[None, :]).ravel()
    pts_dense = jax.vmap(lambda si: chain._point(arm, Q, si, frames))(s_dense)
    dense = jax.vmap(lambda p: gaps(obstacles, p))(pts_dense)
    dense = dense.reshape(P, N_DENSE, obstacles.count)
    # each piece's smallest gap to each obstacle among its inner samples, refined (a contact
    # may sit on either end)
    h = 1.0 / (N_DENSE - 1)
    at = jnp.argmin(dense[:, 1:-1, :], axis=1) + 1  # (P, k)
    pp, kk = jnp.meshgrid(jnp.arange(P), jnp.arange(obstacles.count), indexing="ij")

    def refine(p, k, i):
        row = tuple(a[k] for a in _rows(obstacles))
        return _refine(arm, Q, row, p + (i - 1) * h, p + (i + 1) * h, p + i * h)

    local, local_s = jax.vmap(jax.vmap(refine))(pp, kk, at)
    tip = chain._tip_pose(arm, Q)
    return dict(
        forces=forces, Q=Q, lo=lo, hi=hi, tip=tip, points=pts, headings=th, normal=f_n,
        tangential=ft, slip=slip, lengths=L, min_gap=g, min_s=s_min, min_obstacle=k_min,
        dense=dense, local=local, local_s=local_s, tip_gaps=gaps(obstacles, tip[:2]),
    )  # fmt: skip


@quick
def _tip_jacobian(b, lay, x, obstacles, fmax, fcmax, law):
    """d tip / d (forces / fmax) at x by the implicit function theorem on :func:`_equalities`."""
    M, K, T, _, _ = _sizes(b, lay, law)
    nu = 2 * M

    def h(u, y):
        return _equalities(jnp.concatenate([u, y]), b, lay, obstacles, fmax, fcmax, law)

    def tip(u, y):
        xb = _parts(jnp.concatenate([u, y]), K, T)[0]
        _, arm, Q, _, _, _ = _adapted.configuration(b, lay, xb, fmax, fcmax)
        return chain._tip_pose(arm, Q)

    u, y = x[:nu], x[nu:]
    dy = -jnp.linalg.solve(jax.jacfwd(h, 1)(u, y), jax.jacfwd(h, 0)(u, y))
    return jax.jacfwd(tip, 0)(u, y) + jax.jacfwd(tip, 1)(u, y) @ dy


# --- the kernel's view of an equilibrium ----------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Step:
    """The kernel's view of an equilibrium: the break layout (K interior contacts), x, and per
    contact (the K interior ones, then a tip contact where T = 1) its code, obstacle and mu, and
    the anchors each contact's slip of the next step is measured from."""

    modules: tuple
    x: np.ndarray
    codes: np.ndarray
    idx: np.ndarray
    mu: np.ndarray
    anchor: tuple  # (points (K, 2) [m], headings (K,) [rad], sigma (K,), lengths (K,) [m])
    tip_anchor: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    report: dict = None

    @property
    def K(self) -> int:
        return len(self.modules)

    @property
    def T(self) -> int:
        return len(self.codes) - len(self.modules)

    def law(self) -> dict:
        """The kernels' view of the contacts' law (:func:`_equalities`)."""
        return dict(idx=self.idx, codes=self.codes, mu=self.mu, anchor=self.anchor,
                    tip_anchor=self.tip_anchor)  # fmt: skip


def _empty_anchor():
    return (np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))


def at_rest(b) -> Step:
    """The straight arm at rest: no force, no contact."""
    M = body.n_modules(b)
    n = _pieces.piece_modes(b)
    x = np.zeros(2 * M + M * n)
    return Step((), x, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0), _empty_anchor())


class Context:
    """The fixed inputs of a load path or a plan: body, obstacles and the kernels' scales; it
    runs the kernels on a :class:`Step`."""

    def __init__(self, b, obstacles: Obstacles):
        self.b, self.obstacles = b, obstacles
        self.M = body.n_modules(b)
        self.fmax = np.ones(self.M)
        self.fcmax = np.asarray(body.stiffness_scale(b) / body.length_scale(b) ** 2, np.float64)
        self.L0 = float(body.length_scale(b))
        self.mu_of = np.asarray(obstacles.friction, dtype=np.float64)

    def lay(self, modules):
        return _pieces.structure(self.M, modules)

    def solve(self, st: Step, u) -> tuple[Step, float]:
        """The kernel at scaled forces u (2 M,) from st (its pattern and anchors held)."""
        x0 = np.array(st.x, dtype=np.float64)
        x0[: 2 * self.M] = u
        free = np.arange(x0.shape[0]) >= 2 * self.M
        args = (self.b, self.lay(st.modules), x0, free, self.obstacles, self.fmax, self.fcmax,
                st.law())  # fmt: skip
        x, res = PROGRAMS(_solve_kernel, *args)
        x, res = np.asarray(x), float(res)
        ok = bool(np.all(np.isfinite(x))) and res <= RESIDUAL_TOL
        return dataclasses.replace(st, x=x, report=None), (res if ok else np.inf)

    def report(self, st: Step) -> dict:
        args = (self.b, self.lay(st.modules), st.x, self.obstacles, self.fmax, self.fcmax,
                st.law())  # fmt: skip
        return {k: np.asarray(v) for k, v in PROGRAMS(_report, *args).items()}

    def tip_jacobian(self, st: Step) -> np.ndarray:
        """d tip / d (forces / fmax) at st, its pattern, anchors and contacts held
        (:func:`_tip_jacobian`)."""
        args = (self.b, self.lay(st.modules), st.x, self.obstacles, self.fmax, self.fcmax,
                st.law())  # fmt: skip
        return np.asarray(_adapted.run_program(_tip_jacobian, *args))


def dropped(ctx: Context, st: Step, i: int) -> Step:
    """st without contact i: an interior one's two pieces merged (``adapted.drop_breaks``)."""
    K, T = st.K, st.T
    keep = np.arange(K + T) != i
    xb, ft, tipv = _parts(st.x, K, T)
    if i >= K:  # the tip contact
        return Step(st.modules, np.concatenate([xb, ft]), st.codes[keep], st.idx[keep],
                    st.mu[keep], st.anchor)  # fmt: skip
    modules, xb = _adapted.drop_breaks(ctx.b, st.modules, xb, keep[:K])
    x = np.concatenate([xb, ft[keep[:K]], tipv])
    anchor = tuple(a[keep[:K]] for a in st.anchor)
    return Step(modules, x, st.codes[keep], st.idx[keep], st.mu[keep], anchor, st.tip_anchor)


def inserted(ctx: Context, st: Step, module: int, sigma: float, obstacle: int) -> Step:
    """st with a new interior contact (f = 0, f_t = 0, code FREE) at ``sigma`` of ``module``:
    the piece that holds it split in two with the same curvature (a polynomial restricted to a
    sub-arc keeps its degree, so the split is exact)."""
    b, M, K = ctx.b, ctx.M, st.K
    lay = ctx.lay(st.modules)
    xb, ft, tipv = _parts(st.x, K, st.T)
    u, c, f, alpha, mu = _adapted.unpack(b, lay, xb)
    owner, lo, hi = _pieces.arcs(M, st.modules, c)
    p = int(np.flatnonzero((owner == module) & (lo <= sigma))[-1])
    tau = (sigma - lo[p]) / (hi[p] - lo[p])
    halves = np.asarray(
        _pieces.projected_modes(
            alpha.shape[1], np.stack([alpha[p], alpha[p]]), np.array([0.0, tau]),
            np.array([tau, 1.0]),
        )
    )  # fmt: skip
    new_alpha = np.concatenate([alpha[:p], halves, alpha[p + 1 :]])
    i = int(sum((m, cc) < (module, sigma) for m, cc in zip(st.modules, c, strict=True)))
    ins = lambda a, v: np.insert(np.asarray(a), i, v, axis=0)  # noqa: E731
    modules = tuple(int(m) for m in ins(np.asarray(st.modules, dtype=int), module))
    x = np.concatenate([u, ins(c, sigma), ins(f, 0.0), new_alpha.ravel(), ins(mu, 0.0),
                        ins(ft, 0.0), tipv])  # fmt: skip
    anchor = tuple(ins(a, 0.0) for a in st.anchor)
    codes = ins(st.codes, CODE_FREE).astype(np.int32)
    return Step(modules, x, codes, ins(st.idx, obstacle).astype(np.int32),
                ins(st.mu, ctx.mu_of[obstacle]), anchor, st.tip_anchor)  # fmt: skip


def inserted_at_tip(ctx: Context, st: Step, obstacle: int) -> Step:
    """st, which has none, with a contact at the tip end (f_n = f_t = 0, code FREE) on
    ``obstacle``."""
    x = np.concatenate([st.x, [0.0, 0.0]])
    return Step(st.modules, x, np.append(st.codes, CODE_FREE).astype(np.int32),
                np.append(st.idx, obstacle).astype(np.int32),
                np.append(st.mu, ctx.mu_of[obstacle]), st.anchor, np.zeros((1, 2)))  # fmt: skip


def anchored(ctx: Context, st: Step) -> Step:
    """st (solved, with its report) with every contact's anchor moved to where it is now, the
    start of the next step, and a touchdown's code FREE turned into STICK where there is
    friction."""
    rep, K = st.report, st.K
    c = st.x[2 * ctx.M : 2 * ctx.M + K]
    anchor = (rep["points"][:K], rep["headings"][:K], np.array(c), rep["lengths"])
    codes = np.where((st.codes == CODE_FREE) & (st.mu > 0.0), CODE_STICK, st.codes).astype(np.int32)
    return dataclasses.replace(st, anchor=anchor, codes=codes, tip_anchor=rep["points"][K:])


# --- the kernels of the plans: the forces that reach a target, with friction -----------------


@quick
def anchor_of(b, lay, x, fmax, fcmax, obstacles, law):
    """The anchors a step from the equilibrium x measures its slips from: the interior
    contacts' (points, headings, arc fractions, module lengths) and a tip contact's point."""
    M, K, T, _, _ = _sizes(b, lay, law)
    xb = _parts(x, K, T)[0]
    _, _, _, _, _, pts, th, _, L, _ = _contact_frame(
        b, lay, xb, fmax, fcmax, obstacles, law["idx"][:K]
    )
    tip = jnp.broadcast_to(_tip_frame(b, lay, xb, fmax, fcmax, obstacles, law, K, T)[0], (T, 2))
    return (pts, th, xb[2 * M : 2 * M + K], L), tip


@quick
def plan_kernel(b, lay, x0, free, obstacles, target, weights, fmax, fcmax, law):
    """The frictional equalities with the forces free and the planner's tip objective (a
    Gauss–Newton SQP as in :mod:`~smoothcurve.contact.adapted`). Returns (x, max |h|, |e|^2)."""
    M, K, T, _, _ = _sizes(b, lay, law)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, fmax, fcmax, law)  # noqa: E731

    def e_fn(x):
        return _adapted.objective(_parts(x, K, T)[0], b, lay, target, weights, fmax, fcmax)

    x = _adapted.gauss_newton(h_fn, e_fn, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x)), initial=0.0), jnp.sum(e_fn(x) ** 2)


def phases(z, nu: int, nf: int):
    """The two equilibria of a two-leg schedule from z = [u_G, u_F, rest_G, rest_F]."""
    rest = nf - nu
    xg = jnp.concatenate([z[:nu], z[2 * nu : 2 * nu + rest]])
    xf = jnp.concatenate([z[nu : 2 * nu], z[2 * nu + rest :]])
    return xg, xf


@quick
def two_leg_kernel(b, lay, z0, free, obstacles, target, weights, fmax, fcmax, law_g, codes_f):
    """A schedule of two legs, rest -> G -> F: the equilibrium at G in the pattern that the
    ramp from rest ends in (``law_g``: slipping or frictionless contacts), and the one at F in
    ``codes_f``, whose sticking contacts are anchored where they rest at G. Both forces free,
    the tip of F drawn to the target. Returns (z, max |h|, |e|^2)."""
    M, K, T, _, _ = _sizes(b, lay, law_g)
    nu, nf = 2 * M, z0.shape[0] // 2

    def h_fn(z):
        xg, xf = phases(z, nu, nf)
        anchor, tip = anchor_of(b, lay, xg, fmax, fcmax, obstacles, law_g)
        law_f = dict(law_g, codes=codes_f, anchor=anchor, tip_anchor=tip)
        args = (b, lay, obstacles, fmax, fcmax)
        hg = _equalities(xg, *args, law_g)  # no STICK in law_g: its anchors are not used
        return jnp.concatenate([hg, _equalities(xf, *args, law_f)])

    def e_fn(z):
        xb = _parts(phases(z, nu, nf)[1], K, T)[0]
        return _adapted.objective(xb, b, lay, target, weights, fmax, fcmax)

    z = _adapted.gauss_newton(h_fn, e_fn, z0, free, 2 * nu)
    return z, jnp.max(jnp.abs(h_fn(z)), initial=0.0), jnp.sum(e_fn(z) ** 2)


def rescaled(x, M: int, K: int, T: int, force_from, force_to, fc_from: float, fc_to: float):
    """x of one scaling of the forces (actuators by force_from (M,), contacts by fc_from [N])
    in another."""
    x = np.array(x, dtype=np.float64)
    x[: 2 * M] *= np.repeat(np.asarray(force_from, float) / np.asarray(force_to, float), 2)
    x[2 * M + K : 2 * M + 2 * K] *= fc_from / fc_to
    x[x.shape[0] - K - 2 * T :] *= fc_from / fc_to
    return x

"""Coulomb friction at the contacts of the contact-adapted model, and the path-dependent statics
it makes (docs/friction.md).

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
the load path (:func:`solve_frictional`).

Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import quick
from .._core.results import RESULTS
from ..model import body, chain
from ..model.energy import backbone_normal
from . import adapted as _adapted
from .shapes import Obstacles, _refine, _rows, gaps, min_gap, normal_of

STICK, SLIP, SEPARATED = "stick", "slip", "separated"
_STICK, _FORWARD, _BACKWARD, _FREE = 0, 1, -1, 2  # the kernel's codes (module docstring)
DEFAULT_STEPS = 20  # load steps of the ramp from rest
N_DENSE = 257  # samples a piece in the dense gap check
RESIDUAL_TOL = 1e-10  # largest scaled equality residual of a solved step
PENETRATION_TOL = 1e-9  # L0: a deeper gap minimum is a new contact
FORCE_TOL = 1e-9  # EI / L0^2: a normal force below -FORCE_TOL releases its contact
CONE_TOL = 1e-9  # relative: |f_t| above (1 + CONE_TOL) mu f_n leaves the cone
SLIP_TOL = 1e-12  # L0: a slip this small against its direction sticks
NEAR = 1e-6  # margins of near_active_set_change (L0, EI / L0^2, relative cone)
MAX_ROUNDS = 12  # stick/slip/release rounds of one step
MAX_HALVINGS = 6  # a step that does not converge is halved at most this often
MAX_TOUCHDOWNS = 8  # new contacts one step may make


# --- the kernel -----------------------------------------------------------------------------


def _contact_frame(b, lay, xb, fmax, fcmax, obstacles, idx):
    """Of x's base part: (forces, piece arm, Q, s, f_N [N], points (K, 2), headings (K,),
    repulsions f_n (K,) [N], each contact's module length (K,) [m], frames)."""
    forces, arm, Q, s, f_N, _ = _adapted._shape(b, lay, xb, fmax, fcmax)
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


def _equalities(x, b, lay, obstacles, idx, fmax, fcmax, codes, mu, anchor):
    """The adapted model's equalities with the tangential forces f_t = x[-K:] fcmax, then one
    friction row per contact (module docstring)."""
    M, K, n, P = _adapted._sizes(b, lay)
    xb, ft = x[: x.shape[0] - K], x[x.shape[0] - K :] * fcmax
    h = _adapted._equalities(xb, b, lay, obstacles, idx, fmax, fcmax)
    if not K:
        return h
    _, arm, Q, s, _, pts, th, f_n, L, frames = _contact_frame(
        b, lay, xb, fmax, fcmax, obstacles, idx
    )
    tips = chain._tip_jacobians(arm, Q)

    def work(si, F):  # the tangential force's generalised force on every piece's modes [N m]
        J = chain._point_jacobian(arm, Q, si, frames, tips)
        return jnp.einsum("d,dmk->mk", F, J[:, :, :-1])

    tangents = jnp.stack([jnp.cos(th), jnp.sin(th)], axis=1) * ft[:, None]
    r_t = jnp.sum(jax.vmap(work)(s, tangents), axis=0)
    h = h.at[: P * n].add(r_t.ravel() / body.moment_scale(b))
    c = xb[2 * M : 2 * M + K]
    delta = _slip(pts, th, c, L, anchor) / body.length_scale(b)
    slip_row = (ft + jnp.where(codes == _FREE, 0.0, codes * mu * f_n)) / fcmax
    return jnp.concatenate([h, jnp.where(codes == _STICK, delta, slip_row)])


def _no_objective(x):
    return jnp.zeros((1,))


@quick
def _solve_kernel(b, lay, x0, free, obstacles, idx, fmax, fcmax, codes, mu, anchor):
    """:mod:`~smoothcurve.contact.adapted`'s Gauss–Newton on the frictional equalities, the
    entries where ``free`` is False held. Returns (x, max |h|)."""
    M, K, _, _ = _adapted._sizes(b, lay)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, idx, fmax, fcmax, codes, mu, anchor)  # noqa: E731
    x = _adapted._gauss_newton(h_fn, _no_objective, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x)), initial=0.0)


@quick
def _report(b, lay, x, obstacles, idx, fmax, fcmax, anchor):
    """What a step is judged by, for one x: the forces, the pieces' Q and arcs, the tip, each
    contact's point, heading, f_n [N], f_t [N] and slip [m] from ``anchor``, and the smallest
    gap (refined) with where it is (piece arm coordinate, obstacle)."""
    M, K, _, _ = _adapted._sizes(b, lay)
    xb = x[: x.shape[0] - K]
    forces, arm, Q, s, _, pts, th, f_n, L, _ = _contact_frame(
        b, lay, xb, fmax, fcmax, obstacles, idx
    )
    _, _, _, _, _, (lo, hi) = _adapted._shape(b, lay, xb, fmax, fcmax)
    c = xb[2 * M : 2 * M + K]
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
    return dict(
        forces=forces, Q=Q, lo=lo, hi=hi, tip=chain._tip_pose(arm, Q), points=pts, headings=th,
        normal=f_n, tangential=x[x.shape[0] - K :] * fcmax, slip=_slip(pts, th, c, L, anchor),
        lengths=L, min_gap=g, min_s=s_min, min_obstacle=k_min, dense=dense, local=local,
        local_s=local_s,
    )  # fmt: skip


@quick
def _tip_jacobian(b, lay, x, obstacles, idx, fmax, fcmax, codes, mu, anchor):
    """d tip / d (forces / fmax) at x by the implicit function theorem on :func:`_equalities`."""
    M, K, _, _ = _adapted._sizes(b, lay)
    nu = 2 * M

    def h(u, y):
        z = jnp.concatenate([u, y])
        return _equalities(z, b, lay, obstacles, idx, fmax, fcmax, codes, mu, anchor)

    def tip(u, y):
        z = jnp.concatenate([u, y])
        _, arm, Q, _, _, _ = _adapted._shape(b, lay, z[: z.shape[0] - K], fmax, fcmax)
        return chain._tip_pose(arm, Q)

    u, y = x[:nu], x[nu:]
    dy = -jnp.linalg.solve(jax.jacfwd(h, 1)(u, y), jax.jacfwd(h, 0)(u, y))
    return jax.jacfwd(tip, 0)(u, y) + jax.jacfwd(tip, 1)(u, y) @ dy


# --- the state of one equilibrium -------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FrictionContact:
    """One contact of a frictional equilibrium.

    Attributes:
        module: its module (0-based); sigma: its arc fraction of the module.
        obstacle: the obstacle's index.
        force: the signed normal force [N] along the backbone normal [sin phi, -cos phi]
            (model.md §4's convention, as in the frictionless results).
        normal_force: f_n = F . n_out >= 0 [N], the force's part along the obstacle's normal.
        friction_force: f_t [N] along the backbone's tangent, positive towards the tip.
        state: "stick", "slip" or "separated" (released in this step; forces 0).
        friction_used: |f_t| / (mu f_n) (0 where mu = 0 or f_n = 0).
        slip: the slip delta [m] over the last step (docs/friction.md).
        point: the contact point [m], (2,); heading: the backbone's heading there [rad].
    """

    module: int
    sigma: float
    obstacle: int
    force: float
    normal_force: float
    friction_force: float
    state: str
    friction_used: float
    slip: float
    point: np.ndarray
    heading: float

    def to_json(self, n_modules: int) -> dict:
        return {
            "module": self.module,
            "sigma": self.sigma,
            "s": float(self.module + self.sigma) if n_modules > 1 else self.sigma,
            "force": self.force,
            "friction_force": self.friction_force,
            "state": self.state,
            "friction_used": self.friction_used,
            "obstacle": self.obstacle,
            "point": [float(v) for v in self.point],
        }


@dataclasses.dataclass(frozen=True)
class FrictionalEquilibrium:
    """An equilibrium of the contact-adapted model with Coulomb friction, the end of a load path
    (:func:`solve_frictional`); pass it as ``previous`` to load on from it.

    Attributes:
        forces: (M, 2) actuator forces [N].
        pieces: the :class:`~smoothcurve.contact.adapted.Pieces`.
        contacts: the contacts (:class:`FrictionContact`), base to tip; those released in the
            last step last, with state "separated".
        tip_pose: [x (m), y (m), heading (rad)].
        status: a :class:`~smoothcurve._core.results.RESULTS` member.
        reason: why it is not solved ("" when it is).
        residual: max |scaled equalities| of the last step.
        min_gap: the smallest gap [m] (+inf without obstacles).
        near_active_set_change: a contact almost releases, almost leaves (or enters) its
            friction cone, or an obstacle not touched is almost touched: derivatives within this
            stick/slip pattern hold only up to such a change.
        steps: load steps taken to reach it (halvings and touchdowns included).
    """

    forces: np.ndarray
    pieces: _adapted.Pieces
    contacts: list
    tip_pose: np.ndarray
    status: RESULTS
    reason: str
    residual: float
    min_gap: float
    near_active_set_change: bool
    steps: int
    _step: _Step = dataclasses.field(repr=False, default=None)

    @property
    def message(self) -> str:
        return self.status.message

    @property
    def active(self) -> list:
        """The contacts that touch (stick or slip)."""
        return [c for c in self.contacts if c.state != SEPARATED]

    @classmethod
    def from_json(cls, data: dict, b, obstacles: Obstacles) -> FrictionalEquilibrium:
        """The equilibrium of a result's JSON (``statics.describe.frictional_json``, its
        ``friction_state``), to load on from: the CLI's ``statics --from``. The body and the
        obstacles are the problem's."""
        obstacles = _as_obstacles(obstacles)
        try:
            state = data["friction_state"]
            K = len(state["layout"])
            st = _Step(
                modules=tuple(int(m) for m in state["layout"]),
                x=np.asarray(state["x"], dtype=np.float64),
                codes=np.asarray(state["codes"], dtype=np.int32).reshape(K),
                idx=np.asarray(state["obstacles"], dtype=np.int32).reshape(K),
                mu=np.asarray(state["friction"], dtype=np.float64).reshape(K),
                anchor=(
                    np.asarray(state["anchor"]["points"], dtype=np.float64).reshape(K, 2),
                    np.asarray(state["anchor"]["headings"], dtype=np.float64).reshape(K),
                    np.asarray(state["anchor"]["sigma"], dtype=np.float64).reshape(K),
                    np.asarray(state["anchor"]["lengths"], dtype=np.float64).reshape(K),
                ),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                "not the JSON of a frictional equilibrium (no valid friction_state: "
                f"{type(err).__name__}: {err})"
            ) from None
        ctx = _Context(b, obstacles)
        M, n = ctx.M, _adapted.piece_modes(b)
        if st.x.shape != (2 * M + (M + K) * n + 4 * K,) or not np.all(np.isfinite(st.x)):
            raise ValueError(
                "the friction_state does not fit this problem's body (its layout and unknowns "
                f"have {st.x.size} values, the body needs {2 * M + (M + K) * n + 4 * K})"
            )
        if K and (st.idx.max() >= obstacles.count or st.idx.min() < 0):
            raise ValueError("the friction_state names an obstacle this problem does not have")
        st = dataclasses.replace(st, mu=np.asarray(obstacles.friction)[st.idx].astype(float))
        return _result(ctx, st, [], 0)

    def tip_jacobian(self, b, obstacles) -> np.ndarray:
        """d tip_pose / d forces, (3, 2 M) [m/N, m/N, rad/N]: implicit, through the equalities of
        this stick/slip pattern with its anchors and contacts held (valid until the pattern
        changes: ``near_active_set_change``)."""
        ctx = _Context(b, _as_obstacles(obstacles))
        st = self._step
        args = (b, ctx.lay(st.modules), st.x, ctx.obstacles, st.idx, ctx.fmax, ctx.fcmax,
                st.codes, st.mu, st.anchor)  # fmt: skip
        return np.asarray(_adapted._run(_tip_jacobian, *args))


@dataclasses.dataclass(frozen=True)
class _Step:
    """The kernel's view of an equilibrium: the break layout, x, the codes and the contacts'
    obstacles, mu and anchors (where each contact's slip of the next step is measured from)."""

    modules: tuple
    x: np.ndarray
    codes: np.ndarray
    idx: np.ndarray
    mu: np.ndarray
    anchor: tuple  # (points (K, 2) [m], headings (K,) [rad], sigma (K,), lengths (K,) [m])
    report: dict = None


def state_json(eq: FrictionalEquilibrium) -> dict:
    """What loading on from ``eq`` needs, as JSON (:meth:`FrictionalEquilibrium.from_json`)."""
    return _state_json(eq._step)


def _state_json(st: _Step) -> dict:
    """What loading on needs, as JSON: the break layout, the unknowns x (scaled), the codes,
    the contacts' obstacles and friction coefficients, and their anchors."""
    points, headings, sigma, lengths = st.anchor
    return {
        "layout": [int(m) for m in st.modules],
        "x": [float(v) for v in st.x],
        "codes": [int(v) for v in st.codes],
        "obstacles": [int(v) for v in st.idx],
        "friction": [float(v) for v in st.mu],
        "anchor": {
            "points": np.asarray(points, dtype=float).tolist(),
            "headings": [float(v) for v in headings],
            "sigma": [float(v) for v in sigma],
            "lengths": [float(v) for v in lengths],
        },
    }


def _as_obstacles(obstacles) -> Obstacles:
    return obstacles if isinstance(obstacles, Obstacles) else Obstacles.from_list(obstacles)


def _empty_anchor():
    return (np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))


def _rest(b) -> _Step:
    """The straight arm at rest: no force, no contact."""
    M = body.n_modules(b)
    n = _adapted.piece_modes(b)
    x = np.zeros(2 * M + M * n)
    return _Step((), x, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0), _empty_anchor())


class _Context:
    """The fixed inputs of one load path: body, obstacles and the kernels' scales."""

    def __init__(self, b, obstacles: Obstacles):
        self.b, self.obstacles = b, obstacles
        self.M = body.n_modules(b)
        self.fmax = np.ones(self.M)
        self.fcmax = np.asarray(body.stiffness_scale(b) / body.length_scale(b) ** 2, np.float64)
        self.L0 = float(body.length_scale(b))
        self.mu_of = np.asarray(obstacles.friction, dtype=np.float64)

    def lay(self, modules):
        return _adapted._structure(self.M, modules)

    def solve(self, st: _Step, u) -> tuple[_Step, float]:
        """The kernel at scaled forces u (2 M,) from st (its pattern and anchors held)."""
        x0 = np.array(st.x, dtype=np.float64)
        x0[: 2 * self.M] = u
        free = np.arange(x0.shape[0]) >= 2 * self.M
        args = (self.b, self.lay(st.modules), x0, free, self.obstacles, st.idx, self.fmax,
                self.fcmax, st.codes, st.mu, st.anchor)  # fmt: skip
        x, res = _adapted._run(_solve_kernel, *args)
        x, res = np.asarray(x), float(res)
        ok = bool(np.all(np.isfinite(x))) and res <= RESIDUAL_TOL
        return dataclasses.replace(st, x=x, report=None), (res if ok else np.inf)

    def report(self, st: _Step) -> dict:
        args = (self.b, self.lay(st.modules), st.x, self.obstacles, st.idx, self.fmax,
                self.fcmax, st.anchor)  # fmt: skip
        return {k: np.asarray(v) for k, v in _adapted._run(_report, *args).items()}


def _drop(ctx: _Context, st: _Step, i: int) -> _Step:
    """st without contact i: its two pieces merged (``adapted.drop_breaks``)."""
    K = len(st.modules)
    keep = np.arange(K) != i
    modules, xb = _adapted.drop_breaks(ctx.b, st.modules, st.x[: st.x.shape[0] - K], keep)
    x = np.concatenate([xb, st.x[st.x.shape[0] - K :][keep]])
    anchor = tuple(a[keep] for a in st.anchor)
    return _Step(modules, x, st.codes[keep], st.idx[keep], st.mu[keep], anchor)


def _insert(ctx: _Context, st: _Step, module: int, sigma: float, obstacle: int) -> _Step:
    """st with a new contact (f = 0, f_t = 0, code FREE) at ``sigma`` of ``module``: the piece
    that holds it split in two with the same curvature (a polynomial restricted to a sub-arc
    keeps its degree, so the split is exact)."""
    b, M, K = ctx.b, ctx.M, len(st.modules)
    lay = ctx.lay(st.modules)
    u, c, f, alpha, mu = _adapted._unpack(b, lay, st.x[: st.x.shape[0] - K])
    ft = st.x[st.x.shape[0] - K :]
    owner, lo, hi = _adapted._arcs(M, st.modules, c)
    p = int(np.flatnonzero((owner == module) & (lo <= sigma))[-1])
    tau = (sigma - lo[p]) / (hi[p] - lo[p])
    halves = np.asarray(
        _adapted._projected_modes(
            alpha.shape[1], np.stack([alpha[p], alpha[p]]), np.array([0.0, tau]),
            np.array([tau, 1.0]),
        )
    )  # fmt: skip
    new_alpha = np.concatenate([alpha[:p], halves, alpha[p + 1 :]])
    i = int(sum((m, cc) < (module, sigma) for m, cc in zip(st.modules, c, strict=True)))
    ins = lambda a, v: np.insert(np.asarray(a), i, v, axis=0)  # noqa: E731
    modules = tuple(int(m) for m in ins(np.asarray(st.modules, dtype=int), module))
    x = np.concatenate([u, ins(c, sigma), ins(f, 0.0), new_alpha.ravel(), ins(mu, 0.0),
                        ins(ft, 0.0)])  # fmt: skip
    anchor = tuple(ins(a, 0.0) for a in st.anchor)
    codes = ins(st.codes, _FREE).astype(np.int32)
    return _Step(modules, x, codes, ins(st.idx, obstacle).astype(np.int32),
                 ins(st.mu, ctx.mu_of[obstacle]), anchor)  # fmt: skip


def _anchored(ctx: _Context, st: _Step) -> _Step:
    """st (solved, with its report) with every contact's anchor moved to where it is now, the
    start of the next step, and a touchdown's code FREE turned into STICK where there is
    friction."""
    rep, K = st.report, len(st.modules)
    c = st.x[2 * ctx.M : 2 * ctx.M + K]
    anchor = (rep["points"], rep["headings"], np.array(c), rep["lengths"])
    codes = np.where((st.codes == _FREE) & (st.mu > 0.0), _STICK, st.codes).astype(np.int32)
    return dataclasses.replace(st, anchor=anchor, codes=codes)


class _Failed(Exception):
    """A step that no halving, pattern or touchdown settles; its message says why."""


def _settle(ctx: _Context, st: _Step, u, released: list) -> _Step:
    """The equilibrium at scaled forces u from st (its anchors held): solve, then release the
    contact that pulls most, move a sticking contact outside its cone to slip (against f_t),
    and a slipping one that slips against its direction back to stick, until none changes.
    Appends the released contacts to ``released``. Raises :class:`_Failed`."""
    ftol = FORCE_TOL * float(ctx.fcmax)
    for _ in range(MAX_ROUNDS):
        st, res = ctx.solve(st, u)
        if not np.isfinite(res):
            raise _Failed("the frictional equilibrium did not converge")
        rep = ctx.report(st)
        rep["residual"] = res
        st = dataclasses.replace(st, report=rep)
        if not len(st.modules):
            return st
        f_n, f_t, slip = rep["normal"], rep["tangential"], rep["slip"]
        codes = st.codes.copy()
        # a sticking contact outside its cone (a pulling one among them) slips first
        out = (codes == _STICK) & (np.abs(f_t) > st.mu * f_n * (1.0 + CONE_TOL) + ftol)
        if out.any():
            codes[out] = np.where(f_t[out] > 0.0, _BACKWARD, _FORWARD)
            st = dataclasses.replace(st, codes=codes.astype(np.int32))
            continue
        pulling = np.where(codes == _STICK, np.inf, f_n)
        worst = int(np.argmin(pulling))
        if pulling[worst] < -ftol:
            released.append(_contact(ctx, st, worst, SEPARATED))
            st = _drop(ctx, st, worst)
            continue
        moving = (codes == _FORWARD) | (codes == _BACKWARD)
        back = moving & (codes * slip < -SLIP_TOL * ctx.L0)
        if not back.any():
            return st
        codes[back] = _STICK
        st = dataclasses.replace(st, codes=codes.astype(np.int32))
    raise _Failed("the stick/slip pattern did not settle")


def _gap_near(rep: dict, piece: int, obstacle: int) -> tuple[float, float]:
    """(the smallest gap [m] of ``obstacle`` inside ``piece``, refined, and where: its arc
    coordinate in the piece, in [0, 1])."""
    g, s = float(rep["local"][piece, obstacle]), float(rep["local_s"][piece, obstacle])
    return g, s - piece


def _touchdown(ctx: _Context, st: _Step, u_a, u_b, rep_b: dict, released: list):
    """The load between u_a (st, no penetration) and u_b (which penetrates, ``rep_b``) where the
    backbone first touches, found by the Illinois rule on the gap of the penetrated piece and
    obstacle; returns (the equilibrium there with the new contact, its scaled forces)."""
    if st.report is None:
        st = dataclasses.replace(st, report=ctx.report(st))
    P = rep_b["Q"].shape[0]
    piece = int(min(np.floor(rep_b["min_s"]), P - 1))
    k = int(rep_b["min_obstacle"])
    g_a = _gap_near(st.report, piece, k)[0]
    g_b = _gap_near(rep_b, piece, k)[0]
    t_a, t_b, side, best = 0.0, 1.0, 0, None
    for _ in range(60):
        t = t_b - g_b * (t_b - t_a) / (g_b - g_a) if g_b != g_a else 0.5 * (t_a + t_b)
        trial = _settle(ctx, st, u_a + t * (u_b - u_a), released)
        if len(trial.modules) != len(st.modules):  # a contact released on the way: step there
            return trial, u_a + t * (u_b - u_a), False
        g, where = _gap_near(trial.report, piece, k)
        best = (trial, t, where)
        if abs(g) <= 1e-12 * ctx.L0 or (t_b - t_a) <= 1e-13:
            break
        if g < 0.0:
            t_b, g_b = t, g
            g_a = g_a / 2.0 if side == -1 else g_a
            side = -1
        else:
            t_a, g_a = t, g
            g_b = g_b / 2.0 if side == 1 else g_b
            side = 1
    trial, t, where = best
    owner = ctx.lay(trial.modules)[0]
    lo, hi = trial.report["lo"][piece], trial.report["hi"][piece]
    module, sigma = int(owner[piece]), float(lo + where * (hi - lo))
    if module == ctx.M - 1 and sigma > 1.0 - 2.0 / (N_DENSE - 1):
        raise _Failed(
            "the tip end touches an obstacle: a contact at the free end is not modelled in the "
            "frictional statics"
        )
    new = _insert(ctx, trial, module, sigma, k)
    u_t = u_a + t * (u_b - u_a)
    new = _settle(ctx, new, u_t, released)
    return new, u_t, True


def _advance(ctx: _Context, st: _Step, u_a, u_b, released: list, depth=0, touchdowns=0):
    """The equilibrium at scaled forces u_b from st at u_a: one step, halved where it does not
    converge, broken at each touchdown of a new contact. Returns (the anchored equilibrium,
    the steps taken)."""
    try:
        out = _settle(ctx, st, u_b, released)
    except _Failed:
        if depth >= MAX_HALVINGS:
            raise
        mid = 0.5 * (u_a + u_b)
        half, n1 = _advance(ctx, st, u_a, mid, released, depth + 1, touchdowns)
        end, n2 = _advance(ctx, half, mid, u_b, released, depth + 1, touchdowns)
        return end, n1 + n2
    if out.report["min_gap"] >= -PENETRATION_TOL * ctx.L0:
        return _anchored(ctx, out), 1
    if touchdowns >= MAX_TOUCHDOWNS:
        raise _Failed(f"more than {MAX_TOUCHDOWNS} touchdowns in one step")
    new, u_t, _ = _touchdown(ctx, st, u_a, u_b, out.report, released)
    end, n = _advance(ctx, _anchored(ctx, new), u_t, u_b, released, depth, touchdowns + 1)
    return end, n + 1


def _contact(ctx: _Context, st: _Step, i: int, state: str | None = None) -> FrictionContact:
    rep, K = st.report, len(st.modules)
    f_n, f_t = float(rep["normal"][i]), float(rep["tangential"][i])
    mu = float(st.mu[i])
    if state is None:
        state = STICK if st.codes[i] == _STICK else SLIP
    zero = state == SEPARATED
    used = abs(f_t) / (mu * f_n) if (mu > 0.0 and f_n > 0.0 and not zero) else 0.0
    return FrictionContact(
        module=int(st.modules[i]),
        sigma=float(st.x[2 * ctx.M + i]),
        obstacle=int(st.idx[i]),
        force=0.0 if zero else float(st.x[2 * ctx.M + K + i] * ctx.fcmax),
        normal_force=0.0 if zero else f_n,
        friction_force=0.0 if zero else f_t,
        state=state,
        friction_used=float(used),
        slip=float(rep["slip"][i]),
        point=np.asarray(rep["points"][i]),
        heading=float(rep["headings"][i]),
    )


def _result(ctx: _Context, st: _Step, released: list, steps: int, reason: str = ""):
    rep = st.report if st.report is not None else ctx.report(st)
    st = dataclasses.replace(st, report=rep)
    K, L0, ftol = len(st.modules), ctx.L0, FORCE_TOL * float(ctx.fcmax)
    contacts = [_contact(ctx, st, i) for i in range(K)] + released
    Q = rep["Q"]
    pieces = _adapted.Pieces(
        module=ctx.lay(st.modules)[0], sigma=np.stack([rep["lo"], rep["hi"]], axis=1),
        alpha=Q[:, :-1], length=Q[:, -1],
    )  # fmt: skip
    f_n, f_t = rep["normal"], rep["tangential"]
    status = RESULTS.SOLVED
    if reason:
        status = RESULTS.NOT_CONVERGED
    elif rep["min_gap"] < -PENETRATION_TOL * L0:
        status, reason = RESULTS.PENETRATION, "the backbone penetrates an obstacle"
    elif K and (np.any(f_n < -ftol) or np.any(np.abs(f_t) > st.mu * f_n * (1 + CONE_TOL) + ftol)):
        status = RESULTS.CONTACT_INVALID
        reason = "a contact pulls or its friction force leaves the cone"
    near = _near_change(ctx, st, rep)
    return FrictionalEquilibrium(
        forces=rep["forces"].reshape(ctx.M, 2),
        pieces=pieces,
        contacts=contacts,
        tip_pose=rep["tip"],
        status=status,
        reason=reason,
        residual=float(rep.get("residual", np.nan)),
        min_gap=float(rep["min_gap"]),
        near_active_set_change=near,
        steps=steps,
        _step=st,
    )


def _near_change(ctx: _Context, st: _Step, rep: dict) -> bool:
    """Whether the stick/slip pattern or the contact set is within NEAR of a change: a normal
    force near 0, a sticking contact near its cone's edge, a slipping one that almost stops,
    or an obstacle not touched within NEAR L0 of the backbone."""
    touched = set(int(k) for k in st.idx)
    dense = rep["dense"]
    if any(float(np.min(dense[:, :, k])) < NEAR * ctx.L0
           for k in range(dense.shape[2]) if k not in touched):  # fmt: skip
        return True
    if not len(st.modules):
        return False
    f_n, f_t, slip = rep["normal"], rep["tangential"], rep["slip"]
    stick = st.codes == _STICK
    moving = (st.codes == _FORWARD) | (st.codes == _BACKWARD)
    return bool(
        np.any(np.abs(f_n) < NEAR * float(ctx.fcmax))
        or np.any(stick & (st.mu * f_n - np.abs(f_t) < NEAR * st.mu * f_n))
        or np.any(moving & (np.abs(slip) < NEAR * ctx.L0))
    )


def solve_frictional(b, forces, obstacles, previous=None, steps: int | None = None):
    """The equilibrium of actuator forces ``forces`` [N] (M, 2), or (2,) for a segment, among
    ``obstacles`` with Coulomb friction (their ``friction`` coefficients), reached along a load
    path: from ``previous`` (a :class:`FrictionalEquilibrium`, its contacts' stick states and
    material points), or from rest (no force, the straight arm) when it is None. The forces
    change linearly along the path, in ``steps`` equal steps (default: DEFAULT_STEPS from rest,
    1 from ``previous``); a step halves where it does not converge and breaks where a contact
    touches down. Returns a :class:`FrictionalEquilibrium`; a failed path is reported in its
    status and reason, not raised."""
    ctx = _Context(b, _as_obstacles(obstacles))
    F = np.asarray(forces, dtype=np.float64).reshape(ctx.M, 2)
    if previous is None:
        st, n = _rest(b), DEFAULT_STEPS if steps is None else steps
    else:
        if not isinstance(previous, FrictionalEquilibrium) or previous._step is None:
            raise TypeError(
                "previous must be a FrictionalEquilibrium (the result of a frictional solve), "
                f"got {type(previous).__name__}"
            )
        if previous.forces.shape != F.shape:
            raise ValueError(
                f"previous has forces of shape {previous.forces.shape}, this body {F.shape}"
            )
        st, n = previous._step, 1 if steps is None else steps
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    u_from = np.array(st.x[: 2 * ctx.M])
    u_to = F.ravel()
    released: list = []
    taken = 0
    for k in range(1, int(n) + 1):
        u_a = u_from + (k - 1) / n * (u_to - u_from)
        u_b = u_from + k / n * (u_to - u_from)
        released.clear()  # a result reports the releases of its last step
        try:
            st, m = _advance(ctx, st, u_a, u_b, released)
        except _Failed as err:
            return _result(ctx, st, released, taken, str(err))
        taken += m
    return _result(ctx, st, released, taken)


# --- plans: the forces that reach a target, with friction -----------------------------------


def _anchor_of(b, lay, xb, fmax, fcmax, obstacles, idx):
    """The anchor a step from the equilibrium xb (base part) measures its slip from."""
    _, _, _, _, _, pts, th, _, L, _ = _contact_frame(b, lay, xb, fmax, fcmax, obstacles, idx)
    M, K = body.n_modules(b), lay[1].shape[0]
    return pts, th, xb[2 * M : 2 * M + K], L


@quick
def _plan_kernel(b, lay, x0, free, obstacles, idx, target, weights, fmax, fcmax, codes, mu,
                 anchor):  # fmt: skip
    """The frictional equalities with the forces free and the planner's tip objective (a
    Gauss–Newton SQP as in :mod:`~smoothcurve.contact.adapted`). Returns (x, max |h|, |e|^2)."""
    M, K, _, _ = _adapted._sizes(b, lay)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, idx, fmax, fcmax, codes, mu, anchor)  # noqa: E731

    def e_fn(x):
        return _adapted._objective(x[: x.shape[0] - K], b, lay, target, weights, fmax, fcmax)

    x = _adapted._gauss_newton(h_fn, e_fn, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x)), initial=0.0), jnp.sum(e_fn(x) ** 2)


def _phases(z, nu: int, nf: int):
    """The two equilibria of a two-leg schedule from z = [u_G, u_F, rest_G, rest_F]."""
    rest = nf - nu
    xg = jnp.concatenate([z[:nu], z[2 * nu : 2 * nu + rest]])
    xf = jnp.concatenate([z[nu : 2 * nu], z[2 * nu + rest :]])
    return xg, xf


@quick
def _two_leg_kernel(b, lay, z0, free, obstacles, idx, target, weights, fmax, fcmax, codes_g,
                    codes_f, mu):  # fmt: skip
    """A schedule of two legs, rest -> G -> F: the equilibrium at G in the pattern that the
    ramp from rest ends in (``codes_g``, slipping or frictionless contacts), and the one at F
    in ``codes_f``, whose sticking contacts are anchored where they rest at G. Both forces free,
    the tip of F drawn to the target. Returns (z, max |h|, |e|^2)."""
    M, K, _, _ = _adapted._sizes(b, lay)
    nu, nf = 2 * M, z0.shape[0] // 2

    def h_fn(z):
        xg, xf = _phases(z, nu, nf)
        anchor = _anchor_of(b, lay, xg[: nf - K], fmax, fcmax, obstacles, idx)
        args = (b, lay, obstacles, idx, fmax, fcmax)
        hg = _equalities(xg, *args, codes_g, mu, anchor)  # no STICK in codes_g: anchor unused
        return jnp.concatenate([hg, _equalities(xf, *args, codes_f, mu, anchor)])

    def e_fn(z):
        xf = _phases(z, nu, nf)[1]
        return _adapted._objective(xf[: nf - K], b, lay, target, weights, fmax, fcmax)

    z = _adapted._gauss_newton(h_fn, e_fn, z0, free, 2 * nu)
    return z, jnp.max(jnp.abs(h_fn(z)), initial=0.0), jnp.sum(e_fn(z) ** 2)


def _rescaled(x, M: int, K: int, force_from, force_to, fc_from: float, fc_to: float):
    """x of one scaling of the forces (actuators by force_from (M,), contacts by fc_from [N])
    in another."""
    x = np.array(x, dtype=np.float64)
    x[: 2 * M] *= np.repeat(np.asarray(force_from, float) / np.asarray(force_to, float), 2)
    x[2 * M + K : 2 * M + 2 * K] *= fc_from / fc_to
    x[x.shape[0] - K :] *= fc_from / fc_to
    return x


@dataclasses.dataclass(frozen=True)
class FrictionalPlan:
    """A frictional plan of :func:`plan_schedule`: the schedule's waypoints from rest
    (``schedule``, (legs, M, 2) forces [N]; the last is the plan's forces), the equilibrium the
    model plans at the end (``planned``, a :class:`FrictionalEquilibrium` of the planned x),
    the tip's objective |e|^2 (``cost``) and the max residual (``residual``)."""

    schedule: np.ndarray
    planned: FrictionalEquilibrium
    cost: float
    residual: float
    in_bounds: bool


def plan_schedule(problem, ramp: FrictionalEquilibrium, legs: int) -> FrictionalPlan | None:
    """The forces that bring the tip to ``problem.target`` from the frictional equilibrium
    ``ramp`` (a ramp from rest, whose contact layout and end pattern the plan keeps): with
    ``legs`` = 1 the ramp's own pattern at new forces (slipping contacts stay slipping), with
    ``legs`` = 2 a ramp to G in that pattern then a leg to F on which every contact with
    friction sticks where it rested at G. The actuators' bounds are kept as in
    :func:`smoothcurve.contact.adapted.resolve`. None where the ramp's pattern has a sticking
    contact (legs = 2 needs a slipping start)."""
    b, obstacles = problem.segment, problem.obstacles
    ctx = _Context(b, obstacles)
    st = ramp._step
    M, K = ctx.M, len(st.modules)
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    x = _rescaled(st.x, M, K, ctx.fmax, fmax, float(ctx.fcmax), float(fcmax))
    lay = ctx.lay(st.modules)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    target = np.asarray(problem.target, dtype=np.float64)
    common = (obstacles, st.idx, target, weights, fmax, fcmax)
    if legs == 1:

        def solve(start, free):
            out = _adapted._run(_plan_kernel, b, lay, start, free, *common, st.codes, st.mu,
                                st.anchor)  # fmt: skip
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        n_forces = 2 * M
        z0 = x
    else:
        if np.any(st.codes == _STICK):
            return None
        codes_f = np.where(st.mu > 0.0, _STICK, _FREE).astype(np.int32)

        def solve(start, free):
            out = _adapted._run(_two_leg_kernel, b, lay, start, free, *common, st.codes,
                                codes_f, st.mu)  # fmt: skip
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        n_forces = 4 * M
        nu = 2 * M
        z0 = np.concatenate([x[:nu], x[:nu], x[nu:], x[nu:]])
    z, (res, cost), in_bounds = _adapted._bound_rounds(n_forces, z0, solve)
    if legs == 1:
        xs, codes, anchor, schedule = [z], [st.codes], [st.anchor], [z[: 2 * M]]
    else:
        nu, nf = 2 * M, z.shape[0] // 2
        xg, xf = (np.asarray(v) for v in _phases(jnp.asarray(z), nu, nf))
        pts, th, c, L = (
            np.asarray(v)
            for v in _adapted._run(_anchor_of_run, b, lay, xg, fmax, fcmax, obstacles, st.idx)
        )
        xs, codes, schedule = [xf], [codes_f], [xg[:nu], xf[:nu]]
        anchor = [(pts, th, c, L)]
    x_end = _rescaled(xs[0], M, K, fmax, ctx.fmax, float(fcmax), float(ctx.fcmax))
    end = dataclasses.replace(st, x=x_end, codes=codes[0], anchor=anchor[0], report=None)
    planned = _result(ctx, end, [], 0)
    forces = np.stack([np.reshape(u * np.repeat(fmax, 2), (M, 2)) for u in schedule])
    return FrictionalPlan(forces, planned, cost, res, bool(in_bounds))


@quick
def _anchor_of_run(b, lay, x, fmax, fcmax, obstacles, idx):
    K = lay[1].shape[0]
    return _anchor_of(b, lay, x[: x.shape[0] - K], fmax, fcmax, obstacles, idx)

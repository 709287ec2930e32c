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
from .shapes import Obstacles, _refine, _rows, gap_of, gaps, min_gap, normal_of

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
# the compiled kernels, called with their leaves as they are: a load path calls them hundreds
# of times, and each call would otherwise put every input on the device afresh
_PROGRAMS = _adapted.Programs()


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


def _sizes(b, lay, law):
    """(M, K interior contacts, T tip contacts (0 or 1), n, P) of a layout and its law."""
    M, K, n, P = _adapted._sizes(b, lay)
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
    _, arm, Q, _, _, _ = _adapted._shape(b, lay, xb, fmax, fcmax)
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
    slip_row = (f_t + jnp.where(codes == _FREE, 0.0, codes * mu * f_n)) / fcmax
    return jnp.where(codes == _STICK, delta / L0, slip_row)


def _equalities(x, b, lay, obstacles, fmax, fcmax, law):
    """The adapted model's equalities with each interior contact's tangential force f_t and a
    tip contact's force f_n n_out + f_t t_obs (T = 1), then one friction row per contact and
    a tip contact's gap (module docstring; ``law``: :meth:`_Step.law`)."""
    M, K, T, n, P = _sizes(b, lay, law)
    xb, ft, tipv = _parts(x, K, T)
    ft, tipv = ft * fcmax, tipv * fcmax
    h = _adapted._equalities(xb, b, lay, obstacles, law["idx"][:K], fmax, fcmax)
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
    M, K, _, _ = _adapted._sizes(b, lay)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, fmax, fcmax, law)  # noqa: E731
    x = _adapted._gauss_newton(h_fn, _no_objective, x0, free, 2 * M + 2 * K)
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
    _, _, _, _, _, (lo, hi) = _adapted._shape(b, lay, xb, fmax, fcmax)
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
        _, arm, Q, _, _, _ = _adapted._shape(b, lay, xb, fmax, fcmax)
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
        at_tip: a contact at the tip end (sigma = 1 of the last module), where the backbone
            meets the obstacle at an angle: ``force`` is then f_n along the obstacle's normal
            and f_t acts along the obstacle's tangent, oriented towards the tip.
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
    at_tip: bool = False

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
            **({"at_tip": True} if self.at_tip else {}),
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
            C = len(state["codes"])
            st = _Step(
                modules=tuple(int(m) for m in state["layout"]),
                x=np.asarray(state["x"], dtype=np.float64),
                codes=np.asarray(state["codes"], dtype=np.int32).reshape(C),
                idx=np.asarray(state["obstacles"], dtype=np.int32).reshape(C),
                mu=np.asarray(state["friction"], dtype=np.float64).reshape(C),
                anchor=(
                    np.asarray(state["anchor"]["points"], dtype=np.float64).reshape(K, 2),
                    np.asarray(state["anchor"]["headings"], dtype=np.float64).reshape(K),
                    np.asarray(state["anchor"]["sigma"], dtype=np.float64).reshape(K),
                    np.asarray(state["anchor"]["lengths"], dtype=np.float64).reshape(K),
                ),
                tip_anchor=np.asarray(state["tip_anchor"], dtype=np.float64).reshape(C - K, 2),
            )
            if C - K not in (0, 1):
                raise ValueError(f"{C - K} tip contacts (0 or 1)")
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                "not the JSON of a frictional equilibrium (no valid friction_state: "
                f"{type(err).__name__}: {err})"
            ) from None
        ctx = _Context(b, obstacles)
        M, n = ctx.M, _adapted.piece_modes(b)
        size = 2 * M + (M + K) * n + 4 * K + 2 * st.T
        if st.x.shape != (size,) or not np.all(np.isfinite(st.x)):
            raise ValueError(
                "the friction_state does not fit this problem's body (its layout and unknowns "
                f"have {st.x.size} values, the body needs {size})"
            )
        if C and (st.idx.max() >= obstacles.count or st.idx.min() < 0):
            raise ValueError("the friction_state names an obstacle this problem does not have")
        st = dataclasses.replace(st, mu=np.asarray(obstacles.friction)[st.idx].astype(float))
        return _result(ctx, st, [], 0)

    def tip_jacobian(self, b, obstacles) -> np.ndarray:
        """d tip_pose / d forces, (3, 2 M) [m/N, m/N, rad/N]: implicit, through the equalities of
        this stick/slip pattern with its anchors and contacts held (valid until the pattern
        changes: ``near_active_set_change``)."""
        ctx = _Context(b, _as_obstacles(obstacles))
        st = self._step
        args = (b, ctx.lay(st.modules), st.x, ctx.obstacles, ctx.fmax, ctx.fcmax, st.law())
        return np.asarray(_adapted._run(_tip_jacobian, *args))


@dataclasses.dataclass(frozen=True)
class _Step:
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


def state_json(eq: FrictionalEquilibrium) -> dict:
    """What loading on from ``eq`` needs, as JSON (:meth:`FrictionalEquilibrium.from_json`)."""
    return _state_json(eq._step)


def _state_json(st: _Step) -> dict:
    """What loading on needs, as JSON: the break layout, the unknowns x (scaled), the codes,
    the contacts' obstacles and friction coefficients, and their anchors."""
    points, headings, sigma, lengths = st.anchor
    return {
        "layout": [int(m) for m in st.modules],
        "tip_anchor": np.asarray(st.tip_anchor, dtype=float).tolist(),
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
        args = (self.b, self.lay(st.modules), x0, free, self.obstacles, self.fmax, self.fcmax,
                st.law())  # fmt: skip
        x, res = _PROGRAMS(_solve_kernel, *args)
        x, res = np.asarray(x), float(res)
        ok = bool(np.all(np.isfinite(x))) and res <= RESIDUAL_TOL
        return dataclasses.replace(st, x=x, report=None), (res if ok else np.inf)

    def report(self, st: _Step) -> dict:
        args = (self.b, self.lay(st.modules), st.x, self.obstacles, self.fmax, self.fcmax,
                st.law())  # fmt: skip
        return {k: np.asarray(v) for k, v in _PROGRAMS(_report, *args).items()}


def _drop(ctx: _Context, st: _Step, i: int) -> _Step:
    """st without contact i: an interior one's two pieces merged (``adapted.drop_breaks``)."""
    K, T = st.K, st.T
    keep = np.arange(K + T) != i
    xb, ft, tipv = _parts(st.x, K, T)
    if i >= K:  # the tip contact
        return _Step(st.modules, np.concatenate([xb, ft]), st.codes[keep], st.idx[keep],
                     st.mu[keep], st.anchor)  # fmt: skip
    modules, xb = _adapted.drop_breaks(ctx.b, st.modules, xb, keep[:K])
    x = np.concatenate([xb, ft[keep[:K]], tipv])
    anchor = tuple(a[keep[:K]] for a in st.anchor)
    return _Step(modules, x, st.codes[keep], st.idx[keep], st.mu[keep], anchor, st.tip_anchor)


def _insert(ctx: _Context, st: _Step, module: int, sigma: float, obstacle: int) -> _Step:
    """st with a new interior contact (f = 0, f_t = 0, code FREE) at ``sigma`` of ``module``:
    the piece that holds it split in two with the same curvature (a polynomial restricted to a
    sub-arc keeps its degree, so the split is exact)."""
    b, M, K = ctx.b, ctx.M, st.K
    lay = ctx.lay(st.modules)
    xb, ft, tipv = _parts(st.x, K, st.T)
    u, c, f, alpha, mu = _adapted._unpack(b, lay, xb)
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
                        ins(ft, 0.0), tipv])  # fmt: skip
    anchor = tuple(ins(a, 0.0) for a in st.anchor)
    codes = ins(st.codes, _FREE).astype(np.int32)
    return _Step(modules, x, codes, ins(st.idx, obstacle).astype(np.int32),
                 ins(st.mu, ctx.mu_of[obstacle]), anchor, st.tip_anchor)  # fmt: skip


def _insert_tip(ctx: _Context, st: _Step, obstacle: int) -> _Step:
    """st with a contact at the tip end (f_n = f_t = 0, code FREE) on ``obstacle``."""
    if st.T:
        raise _Failed("a second contact at the tip end")
    x = np.concatenate([st.x, [0.0, 0.0]])
    return _Step(st.modules, x, np.append(st.codes, _FREE).astype(np.int32),
                 np.append(st.idx, obstacle).astype(np.int32),
                 np.append(st.mu, ctx.mu_of[obstacle]), st.anchor, np.zeros((1, 2)))  # fmt: skip


def _anchored(ctx: _Context, st: _Step) -> _Step:
    """st (solved, with its report) with every contact's anchor moved to where it is now, the
    start of the next step, and a touchdown's code FREE turned into STICK where there is
    friction."""
    rep, K = st.report, st.K
    c = st.x[2 * ctx.M : 2 * ctx.M + K]
    anchor = (rep["points"][:K], rep["headings"][:K], np.array(c), rep["lengths"])
    codes = np.where((st.codes == _FREE) & (st.mu > 0.0), _STICK, st.codes).astype(np.int32)
    return dataclasses.replace(st, anchor=anchor, codes=codes, tip_anchor=rep["points"][K:])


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
        if not len(st.codes):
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
    # the tip end touches where it is deeper in than the last piece's inner minimum
    at_tip = bool(rep_b["tip_gaps"][k] < -PENETRATION_TOL * ctx.L0) and (
        piece != P - 1 or rep_b["tip_gaps"][k] <= _gap_near(rep_b, P - 1, k)[0]
    )
    if at_tip:
        piece = P - 1

    def gap(rep):
        return (float(rep["tip_gaps"][k]), 1.0) if at_tip else _gap_near(rep, piece, k)

    g_a, g_b = gap(st.report)[0], gap(rep_b)[0]
    t_a, t_b, side, best = 0.0, 1.0, 0, None
    for _ in range(60):
        t = t_b - g_b * (t_b - t_a) / (g_b - g_a) if g_b != g_a else 0.5 * (t_a + t_b)
        trial = _settle(ctx, st, u_a + t * (u_b - u_a), released)
        if len(trial.codes) != len(st.codes):  # a contact released on the way: step there
            return trial, u_a + t * (u_b - u_a), False
        g, where = gap(trial.report)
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
    if at_tip:
        new = _insert_tip(ctx, trial, k)
    elif module == ctx.M - 1 and sigma > 1.0 - 2.0 / (N_DENSE - 1):
        raise _Failed("a contact slid onto the tip end")
    else:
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
    rep, K = st.report, st.K
    f_n, f_t = float(rep["normal"][i]), float(rep["tangential"][i])
    mu = float(st.mu[i])
    if state is None:
        state = STICK if st.codes[i] == _STICK else SLIP
    zero = state == SEPARATED
    used = abs(f_t) / (mu * f_n) if (mu > 0.0 and f_n > 0.0 and not zero) else 0.0
    tip = i >= K  # the contact at the tip end: f_n along the obstacle's normal
    return FrictionContact(
        module=ctx.M - 1 if tip else int(st.modules[i]),
        sigma=1.0 if tip else float(st.x[2 * ctx.M + i]),
        obstacle=int(st.idx[i]),
        force=0.0 if zero else (f_n if tip else float(st.x[2 * ctx.M + K + i] * ctx.fcmax)),
        normal_force=0.0 if zero else f_n,
        friction_force=0.0 if zero else f_t,
        state=state,
        friction_used=float(used),
        slip=float(rep["slip"][i]),
        point=np.asarray(rep["points"][i]),
        heading=float(rep["headings"][i]),
        at_tip=tip,
    )


def _result(ctx: _Context, st: _Step, released: list, steps: int, reason: str = ""):
    rep = st.report if st.report is not None else ctx.report(st)
    st = dataclasses.replace(st, report=rep)
    C, L0, ftol = len(st.codes), ctx.L0, FORCE_TOL * float(ctx.fcmax)
    contacts = [_contact(ctx, st, i) for i in range(C)] + released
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
    elif C and (np.any(f_n < -ftol) or np.any(np.abs(f_t) > st.mu * f_n * (1 + CONE_TOL) + ftol)):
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
    if not len(st.codes):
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


@quick
def _anchor_of(b, lay, x, fmax, fcmax, obstacles, law):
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
def _plan_kernel(b, lay, x0, free, obstacles, target, weights, fmax, fcmax, law):
    """The frictional equalities with the forces free and the planner's tip objective (a
    Gauss–Newton SQP as in :mod:`~smoothcurve.contact.adapted`). Returns (x, max |h|, |e|^2)."""
    M, K, T, _, _ = _sizes(b, lay, law)
    h_fn = lambda x: _equalities(x, b, lay, obstacles, fmax, fcmax, law)  # noqa: E731

    def e_fn(x):
        return _adapted._objective(_parts(x, K, T)[0], b, lay, target, weights, fmax, fcmax)

    x = _adapted._gauss_newton(h_fn, e_fn, x0, free, 2 * M + 2 * K)
    return x, jnp.max(jnp.abs(h_fn(x)), initial=0.0), jnp.sum(e_fn(x) ** 2)


def _phases(z, nu: int, nf: int):
    """The two equilibria of a two-leg schedule from z = [u_G, u_F, rest_G, rest_F]."""
    rest = nf - nu
    xg = jnp.concatenate([z[:nu], z[2 * nu : 2 * nu + rest]])
    xf = jnp.concatenate([z[nu : 2 * nu], z[2 * nu + rest :]])
    return xg, xf


@quick
def _two_leg_kernel(b, lay, z0, free, obstacles, target, weights, fmax, fcmax, law_g, codes_f):
    """A schedule of two legs, rest -> G -> F: the equilibrium at G in the pattern that the
    ramp from rest ends in (``law_g``: slipping or frictionless contacts), and the one at F in
    ``codes_f``, whose sticking contacts are anchored where they rest at G. Both forces free,
    the tip of F drawn to the target. Returns (z, max |h|, |e|^2)."""
    M, K, T, _, _ = _sizes(b, lay, law_g)
    nu, nf = 2 * M, z0.shape[0] // 2

    def h_fn(z):
        xg, xf = _phases(z, nu, nf)
        anchor, tip = _anchor_of(b, lay, xg, fmax, fcmax, obstacles, law_g)
        law_f = dict(law_g, codes=codes_f, anchor=anchor, tip_anchor=tip)
        args = (b, lay, obstacles, fmax, fcmax)
        hg = _equalities(xg, *args, law_g)  # no STICK in law_g: its anchors are not used
        return jnp.concatenate([hg, _equalities(xf, *args, law_f)])

    def e_fn(z):
        xb = _parts(_phases(z, nu, nf)[1], K, T)[0]
        return _adapted._objective(xb, b, lay, target, weights, fmax, fcmax)

    z = _adapted._gauss_newton(h_fn, e_fn, z0, free, 2 * nu)
    return z, jnp.max(jnp.abs(h_fn(z)), initial=0.0), jnp.sum(e_fn(z) ** 2)


def _rescaled(x, M: int, K: int, T: int, force_from, force_to, fc_from: float, fc_to: float):
    """x of one scaling of the forces (actuators by force_from (M,), contacts by fc_from [N])
    in another."""
    x = np.array(x, dtype=np.float64)
    x[: 2 * M] *= np.repeat(np.asarray(force_from, float) / np.asarray(force_to, float), 2)
    x[2 * M + K : 2 * M + 2 * K] *= fc_from / fc_to
    x[x.shape[0] - K - 2 * T :] *= fc_from / fc_to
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


def patterns(ramp: FrictionalEquilibrium) -> list:
    """The patterns a ramp from rest may end in near ``ramp``: its own, and where a contact
    sticks, each slip direction for all its sticking contacts (kernel codes, one array each)."""
    codes = ramp._step.codes
    out = [codes]
    if np.any(codes == _STICK):
        out += [np.where(codes == _STICK, d, codes).astype(np.int32) for d in (_FORWARD, _BACKWARD)]
    return out


def plan_schedule(problem, ramp: FrictionalEquilibrium, legs: int, codes=None):
    """The forces that bring the tip to ``problem.target`` from the frictional equilibrium
    ``ramp`` (a ramp from rest, whose contact layout the plan keeps) in the pattern ``codes``
    (default: the ramp's, :func:`patterns`): with ``legs`` = 1 the ramp to the forces ends in
    that pattern, with ``legs`` = 2 a ramp to G ends in it and a leg to F follows on which every
    contact with friction sticks where it rested at G. The actuators' bounds are kept as in
    :func:`smoothcurve.contact.adapted.resolve`. Returns a :class:`FrictionalPlan`, or None
    where ``legs`` = 2 and the pattern has a sticking contact (G must end slipping)."""
    b, obstacles = problem.segment, problem.obstacles
    ctx = _Context(b, obstacles)
    st = ramp._step
    M, K, T = ctx.M, st.K, st.T
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    x = _rescaled(st.x, M, K, T, ctx.fmax, fmax, float(ctx.fcmax), float(fcmax))
    lay = ctx.lay(st.modules)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    target = np.asarray(problem.target, dtype=np.float64)
    common = (obstacles, target, weights, fmax, fcmax)
    if codes is not None:
        st = dataclasses.replace(st, codes=np.asarray(codes, dtype=np.int32))
    law = st.law()
    if legs == 1:

        def solve(start, free):
            out = _PROGRAMS(_plan_kernel, b, lay, start, free, *common, law)
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        n_forces, z0 = 2 * M, x
    else:
        if np.any(st.codes == _STICK):
            return None
        codes_f = np.where(st.mu > 0.0, _STICK, _FREE).astype(np.int32)

        def solve(start, free):
            out = _PROGRAMS(_two_leg_kernel, b, lay, start, free, *common, law, codes_f)
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        nu = 2 * M
        n_forces, z0 = 4 * M, np.concatenate([x[:nu], x[:nu], x[nu:], x[nu:]])
    z, (res, cost), in_bounds = _adapted._bound_rounds(n_forces, z0, solve)
    if legs == 1:
        end, schedule = dataclasses.replace(st, x=z, report=None), [z[: 2 * M]]
    else:
        nu, nf = 2 * M, z.shape[0] // 2
        xg, xf = (np.asarray(v) for v in _phases(jnp.asarray(z), nu, nf))
        anchor, tip = _adapted._run(_anchor_of, b, lay, xg, fmax, fcmax, obstacles, law)
        anchor = tuple(np.asarray(a) for a in anchor)
        end = dataclasses.replace(st, x=xf, codes=codes_f, anchor=anchor,
                                  tip_anchor=np.asarray(tip), report=None)  # fmt: skip
        schedule = [xg[:nu], xf[:nu]]
    # the anchors are positions and arc fractions: the same in both scalings
    end = dataclasses.replace(end, x=_rescaled(end.x, M, K, T, fmax, ctx.fmax, float(fcmax),
                                               float(ctx.fcmax)))  # fmt: skip
    planned = _result(ctx, end, [], 0)
    forces = np.stack([np.reshape(u * np.repeat(fmax, 2), (M, 2)) for u in schedule])
    return FrictionalPlan(forces, planned, cost, res, bool(in_bounds))


@dataclasses.dataclass(frozen=True)
class SlipOnset:
    """Where a contact first slips along the ramp from rest (:func:`slip_onset`).

    Attributes:
        load_factor: lambda in (0, 1]: the forces lambda * forces [N] at the onset, or None
            when no contact slips by lambda = 1.
        contact: the contact that reaches its cone's edge first (a :class:`FrictionContact`).
        equilibrium: the :class:`FrictionalEquilibrium` at the onset, every contact sticking.
    """

    load_factor: float | None
    contact: FrictionContact | None
    equilibrium: FrictionalEquilibrium | None


def slip_onset(b, forces, obstacles, steps: int = DEFAULT_STEPS, rtol: float = 1e-9) -> SlipOnset:
    """The load factor lambda at which a sticking contact first reaches |f_t| = mu f_n as the
    actuator forces ramp from rest to ``forces`` [N] ((M, 2), or (2,) for a segment): the ramp
    in ``steps`` steps finds the first step whose end slips, and the Illinois rule finds lambda
    within it to ``rtol``, each trial solved from the last all-stick equilibrium with every
    contact held sticking."""
    ctx = _Context(b, _as_obstacles(obstacles))
    u_to = np.asarray(forces, dtype=np.float64).reshape(ctx.M, 2).ravel()
    st, released = _rest(b), []
    lam_a = 0.0
    for k in range(1, int(steps) + 1):
        lam_b = k / steps
        new, _ = _advance(ctx, st, lam_a * u_to, lam_b * u_to, released)
        if np.any((new.codes == _FORWARD) | (new.codes == _BACKWARD)) and np.any(
            st.codes == _STICK
        ):
            break
        st, lam_a = new, lam_b
    else:
        return SlipOnset(None, None, None)
    sticking = st.codes == _STICK

    def excess(lam):
        trial, res = ctx.solve(st, lam * u_to)
        if not np.isfinite(res):
            raise _Failed("the all-stick equilibrium did not converge within the onset's step")
        rep = ctx.report(trial)
        rep["residual"] = res
        ratio = np.abs(rep["tangential"]) / np.maximum(trial.mu * rep["normal"], 1e-300)
        return float(np.max(np.where(sticking, ratio, -np.inf))) - 1.0, (
            dataclasses.replace(trial, report=rep)
        )

    a, b_ = lam_a, lam_b
    f_a, _ = excess(a) if a > 0 else (-1.0, None)
    f_b, trial = excess(b_)
    side = 0
    for _ in range(100):
        lam = b_ - f_b * (b_ - a) / (f_b - f_a)
        f, trial = excess(lam)
        if abs(f) < 1e-13 or abs(b_ - a) <= rtol * lam:
            break
        if f > 0.0:
            b_, f_b = lam, f
            f_a = f_a / 2.0 if side == 1 else f_a
            side = 1
        else:
            a, f_a = lam, f
            f_b = f_b / 2.0 if side == -1 else f_b
            side = -1
    eq = _result(ctx, trial, [], k)
    rep = trial.report
    ratio = np.abs(rep["tangential"]) / np.maximum(trial.mu * rep["normal"], 1e-300)
    i = int(np.argmax(np.where(sticking, ratio, -np.inf)))
    return SlipOnset(float(lam), eq.contacts[i], eq)

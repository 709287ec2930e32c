"""The frictional statics: an equilibrium of the contact-adapted model with Coulomb friction
and the load path that reaches it (docs/friction.md).

With friction an equilibrium depends on how it was loaded. :func:`solve_frictional` follows the
forces from rest, or from a previous equilibrium, in load steps around the kernel of
:mod:`smoothcurve.contact.friction` (the contact law): each step finds its stick/slip pattern,
releases the contacts that pull and stops where a new contact touches down, and the last one is
a :class:`FrictionalEquilibrium` with its contacts (:class:`FrictionContact`). :func:`slip_onset`
finds the load factor at which a contact first slips along the ramp from rest.

Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._core.results import RESULTS
from ..contact.friction import (
    CODE_BACKWARD,
    CODE_FORWARD,
    CODE_STICK,
    N_DENSE,
    Context,
    Step,
    anchored,
    at_rest,
    dropped,
    inserted,
    inserted_at_tip,
)
from ..contact.shapes import Obstacles
from ..model import pieces as _pieces

STICK, SLIP, SEPARATED = "stick", "slip", "separated"
DEFAULT_STEPS = 20  # load steps of the ramp from rest
PENETRATION_TOL = 1e-9  # L0: a deeper gap minimum is a new contact
FORCE_TOL = 1e-9  # EI / L0^2: a normal force below -FORCE_TOL releases its contact
CONE_TOL = 1e-9  # relative: |f_t| above (1 + CONE_TOL) mu f_n leaves the cone
SLIP_TOL = 1e-12  # L0: a slip this small against its direction sticks
NEAR = 1e-6  # margins of near_active_set_change (L0, EI / L0^2, relative cone)
MAX_ROUNDS = 12  # stick/slip/release rounds of one step
MAX_HALVINGS = 6  # a step that does not converge is halved at most this often
MAX_TOUCHDOWNS = 8  # new contacts one step may make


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
    pieces: _pieces.Pieces
    contacts: list
    tip_pose: np.ndarray
    status: RESULTS
    reason: str
    residual: float
    min_gap: float
    near_active_set_change: bool
    steps: int
    _step: Step = dataclasses.field(repr=False, default=None)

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
            st = Step(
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
        ctx = Context(b, obstacles)
        M, n = ctx.M, _pieces.piece_modes(b)
        size = 2 * M + (M + K) * n + 4 * K + 2 * st.T
        if st.x.shape != (size,) or not np.all(np.isfinite(st.x)):
            raise ValueError(
                "the friction_state does not fit this problem's body (its layout and unknowns "
                f"have {st.x.size} values, the body needs {size})"
            )
        if C and (st.idx.max() >= obstacles.count or st.idx.min() < 0):
            raise ValueError("the friction_state names an obstacle this problem does not have")
        st = dataclasses.replace(st, mu=np.asarray(obstacles.friction)[st.idx].astype(float))
        return equilibrium_of(ctx, st, [], 0)

    def tip_jacobian(self, b, obstacles) -> np.ndarray:
        """d tip_pose / d forces, (3, 2 M) [m/N, m/N, rad/N]: implicit, through the equalities of
        this stick/slip pattern with its anchors and contacts held (valid until the pattern
        changes: ``near_active_set_change``)."""
        return Context(b, _as_obstacles(obstacles)).tip_jacobian(self._step)


def state_json(eq: FrictionalEquilibrium) -> dict:
    """What loading on from ``eq`` needs, as JSON (:meth:`FrictionalEquilibrium.from_json`)."""
    return _state_json(eq._step)


def _state_json(st: Step) -> dict:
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


# --- the load path ---------------------------------------------------------------------------


class _Failed(Exception):
    """A step that no halving, pattern or touchdown settles; its message says why."""


def _settle(ctx: Context, st: Step, u, released: list) -> Step:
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
        out = (codes == CODE_STICK) & (np.abs(f_t) > st.mu * f_n * (1.0 + CONE_TOL) + ftol)
        if out.any():
            codes[out] = np.where(f_t[out] > 0.0, CODE_BACKWARD, CODE_FORWARD)
            st = dataclasses.replace(st, codes=codes.astype(np.int32))
            continue
        pulling = np.where(codes == CODE_STICK, np.inf, f_n)
        worst = int(np.argmin(pulling))
        if pulling[worst] < -ftol:
            released.append(_contact(ctx, st, worst, SEPARATED))
            st = dropped(ctx, st, worst)
            continue
        moving = (codes == CODE_FORWARD) | (codes == CODE_BACKWARD)
        back = moving & (codes * slip < -SLIP_TOL * ctx.L0)
        if not back.any():
            return st
        codes[back] = CODE_STICK
        st = dataclasses.replace(st, codes=codes.astype(np.int32))
    raise _Failed("the stick/slip pattern did not settle")


def _gap_near(rep: dict, piece: int, obstacle: int) -> tuple[float, float]:
    """(the smallest gap [m] of ``obstacle`` inside ``piece``, refined, and where: its arc
    coordinate in the piece, in [0, 1])."""
    g, s = float(rep["local"][piece, obstacle]), float(rep["local_s"][piece, obstacle])
    return g, s - piece


def _touchdown(ctx: Context, st: Step, u_a, u_b, rep_b: dict, released: list):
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
        if trial.T:
            raise _Failed("a second contact at the tip end")
        new = inserted_at_tip(ctx, trial, k)
    elif module == ctx.M - 1 and sigma > 1.0 - 2.0 / (N_DENSE - 1):
        raise _Failed("a contact slid onto the tip end")
    else:
        new = inserted(ctx, trial, module, sigma, k)
    u_t = u_a + t * (u_b - u_a)
    new = _settle(ctx, new, u_t, released)
    return new, u_t, True


def _advance(ctx: Context, st: Step, u_a, u_b, released: list, depth=0, touchdowns=0):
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
        return anchored(ctx, out), 1
    if touchdowns >= MAX_TOUCHDOWNS:
        raise _Failed(f"more than {MAX_TOUCHDOWNS} touchdowns in one step")
    new, u_t, _ = _touchdown(ctx, st, u_a, u_b, out.report, released)
    end, n = _advance(ctx, anchored(ctx, new), u_t, u_b, released, depth, touchdowns + 1)
    return end, n + 1


def _contact(ctx: Context, st: Step, i: int, state: str | None = None) -> FrictionContact:
    rep, K = st.report, st.K
    f_n, f_t = float(rep["normal"][i]), float(rep["tangential"][i])
    mu = float(st.mu[i])
    if state is None:
        state = STICK if st.codes[i] == CODE_STICK else SLIP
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


def equilibrium_of(ctx: Context, st: Step, released: list, steps: int, reason: str = ""):
    rep = st.report if st.report is not None else ctx.report(st)
    st = dataclasses.replace(st, report=rep)
    C, L0, ftol = len(st.codes), ctx.L0, FORCE_TOL * float(ctx.fcmax)
    contacts = [_contact(ctx, st, i) for i in range(C)] + released
    Q = rep["Q"]
    pieces = _pieces.Pieces(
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


def _near_change(ctx: Context, st: Step, rep: dict) -> bool:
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
    stick = st.codes == CODE_STICK
    moving = (st.codes == CODE_FORWARD) | (st.codes == CODE_BACKWARD)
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
    ctx = Context(b, _as_obstacles(obstacles))
    F = np.asarray(forces, dtype=np.float64).reshape(ctx.M, 2)
    if previous is None:
        st, n = at_rest(b), DEFAULT_STEPS if steps is None else steps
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
            return equilibrium_of(ctx, st, released, taken, str(err))
        taken += m
    return equilibrium_of(ctx, st, released, taken)


# --- the onset of slip -----------------------------------------------------------------------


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
    ctx = Context(b, _as_obstacles(obstacles))
    u_to = np.asarray(forces, dtype=np.float64).reshape(ctx.M, 2).ravel()
    st, released = at_rest(b), []
    lam_a = 0.0
    for k in range(1, int(steps) + 1):
        lam_b = k / steps
        new, _ = _advance(ctx, st, lam_a * u_to, lam_b * u_to, released)
        if np.any((new.codes == CODE_FORWARD) | (new.codes == CODE_BACKWARD)) and np.any(
            st.codes == CODE_STICK
        ):
            break
        st, lam_a = new, lam_b
    else:
        return SlipOnset(None, None, None)
    sticking = st.codes == CODE_STICK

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
    eq = equilibrium_of(ctx, trial, [], k)
    rep = trial.report
    ratio = np.abs(rep["tangential"]) / np.maximum(trial.mu * rep["normal"], 1e-300)
    i = int(np.argmax(np.where(sticking, ratio, -np.inf)))
    return SlipOnset(float(lam), eq.contacts[i], eq)

"""Forward contact statics: the equilibrium of given actuator forces among obstacles.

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

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import device_array, jit
from .._core.validate import check_q, is_concrete
from ..contact.shapes import (
    Obstacles,
    check_base_outside,
    check_resolvable,
)
from ..model import body, chain
from ..model.energy import as_loads
from ..model.segment import Segment
from ..model.shape import ModesShape
from ..solver import status_message
from .derivatives import _solve
from .describe import body_json, shape_json
from .kernel import (
    _follower_contact,
    _statics_batch_jit,
    _statics_jit,
    _statics_map_jit,
    arc_modes,
)
from .status import StaticsStatus

# the active set, a solution is flagged near_active_set_change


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
            **shape_json(ModesShape(segment, self.q), forces, self.contacts),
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


# --- follower force among obstacles: residual form, active set along the loading path -------


# --- derivatives: implicit, through the equilibrium with its active contact set ---------------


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
        alpha0 = arc_modes(segment, forces)
    else:
        alpha0 = body.alpha_of(segment, jnp.asarray(q0, dtype=float).reshape(
            (segment.M, -1) if body.is_arm(segment) else (-1,)))  # fmt: skip
    return forces, obstacles, ls, lf, alpha0


# --- public API ---------------------------------------------------------------------------------


def check_inputs(segment, forces, obstacles, loads, q0, n_check, batched=False):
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


_arc_modes_many = jit(jax.vmap(arc_modes, in_axes=(None, 0)))  # one call for a batch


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


def to_solution(out, i=None) -> StaticsSolution:
    """The concrete :class:`StaticsSolution` of a kernel's output (member ``i`` of a batch)."""
    follower = bool(out.get("follower", False))
    pick = (lambda a: np.asarray(a)) if i is None else (lambda a: np.asarray(a)[i])
    arrays = {k: pick(v) for k, v in out.items() if k != "follower"}
    return _solution(arrays, follower)


def solve_statics(
    segment: Segment,
    forces,
    obstacles=(),
    loads=None,
    q0=None,
    n_check: int = 40,
    previous=None,
    steps: int | None = None,
) -> StaticsSolution:
    """The static equilibrium of actuator forces ``(N_a1, N_a2)`` [N] among circular obstacles.

    With friction (an obstacle's ``friction`` > 0) or a ``previous`` equilibrium, the answer
    depends on the load path, and is that of :func:`smoothcurve.statics.friction.solve_frictional`
    in the contact-adapted model: a :class:`~smoothcurve.statics.friction.FrictionalEquilibrium`
    reached from ``previous`` (its contacts' stick states and material points) in ``steps``
    steps (default 1), or from rest (no force) in ``steps`` steps (default 20); every contact
    then carries its friction force and its state (docs/friction.md). Loads, ``q0`` and the
    follower force are not taken on that path.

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
    if previous is not None or (not traced and _frictional(obstacles)):
        return _frictional_statics(segment, forces, obstacles, loads, q0, previous, steps)
    if steps is not None:
        raise ValueError("steps is the load path's: it needs friction or a previous equilibrium")
    if traced:
        if not isinstance(n_check, int) or isinstance(n_check, bool) or n_check < 2:
            raise ValueError(f"n_check must be an integer >= 2, got {n_check!r}")
        forces, obs, ls, lf, alpha0 = _traced_inputs(segment, forces, obstacles, loads, q0)
    else:
        forces, obs, ls, lf, alpha0 = check_inputs(segment, forces, obstacles, loads, q0, n_check)
    if segment.follower_force and obs.count:
        if traced:
            raise NotImplementedError(
                "follower_force=True with obstacles is solved by a Python active-set loop and "
                "cannot be traced (jit, vmap, grad); use follower_force=False"
            )
        out = _follower_contact(segment, forces, obs, ls, lf, alpha0, n_check)
        out["follower"] = True
        return to_solution(out)
    # float64 arrays (not weak Python floats) throughout: a concrete call, a traced one and a
    # derivative rule's primal call then share one compiled kernel
    segment, obs, ls, lf, alpha0 = jax.tree.map(
        lambda v: jnp.asarray(v, dtype=float), (segment, obs, ls, lf, alpha0)
    )
    if not traced:
        out = dict(_statics_jit(segment, forces, obs, ls, lf, alpha0, n_check))
        out["follower"] = segment.follower_force
        return to_solution(out)
    leaves, treedef = jax.tree.flatten((segment, forces, obs, ls, lf, alpha0))
    out = _solve(treedef, n_check, leaves)
    return _solution(out, segment.follower_force)


def _frictional(obstacles) -> bool:
    obs = obstacles if isinstance(obstacles, Obstacles) else Obstacles.from_list(obstacles)
    return obs.frictional


def _frictional_statics(segment, forces, obstacles, loads, q0, previous, steps):
    """:func:`solve_statics` along a load path with friction (its docstring)."""
    if not is_concrete((segment, forces)):
        raise TypeError(
            "the frictional statics follows a load path in Python and cannot be traced (jit, "
            "vmap, grad); FrictionalEquilibrium.tip_jacobian gives its derivatives"
        )
    if loads is not None or q0 is not None:
        raise ValueError("loads and q0 are not taken by the frictional statics (a load path)")
    if getattr(segment, "follower_force", False):
        raise ValueError("follower_force=True is not modelled with friction")
    obs = obstacles if isinstance(obstacles, Obstacles) else Obstacles.from_list(obstacles)
    forces = np.asarray(forces, dtype=np.float64)
    shape = body.force_shape(segment)
    if forces.shape != shape or not np.all(np.isfinite(forces)):
        raise ValueError(f"forces must be finite, of shape {shape} [N], got {forces.tolist()}")
    if np.any(forces < 0.0):
        raise ValueError(f"actuator forces must be >= 0 [N], got {forces.tolist()}")
    from .friction import solve_frictional  # on first use: a frictionless solve never needs it

    return solve_frictional(segment, forces, obs, previous=previous, steps=steps)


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

    On a CPU with one obstacle, vmap is as fast as one solve when the members need the same
    number of stage-1 rounds, but members that diverge (forces 40 and 60 N from one guess, a
    sweep of five) cost far more than as many single solves, since the batched nested while
    loops and line searches run to the slowest member. On CPU use the default; vmap is for
    accelerators and similar members.
    """
    forces, obs, ls, lf, alpha0 = check_inputs(
        segment, forces, obstacles, loads, q0, n_check, batched=True
    )
    kernel = _statics_batch_jit if vectorize else _statics_map_jit
    out = dict(kernel(segment, forces, obs, ls, lf, alpha0, n_check))
    out["follower"] = segment.follower_force
    return [to_solution(out, i) for i in range(forces.shape[0])]

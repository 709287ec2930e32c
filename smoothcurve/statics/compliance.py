"""The tip compliance d(tip pose)/d(tip wrench) at an equilibrium, its contacts held, in either
curvature model. Lengths in m, forces in N, moments in N m, angles in rad."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit, quick
from .._core.names import Model, model_for
from ..contact.adapted import compliance_of
from ..model import body
from .adapted import solve_statics_adapted
from .derivatives import _kkt_unknowns
from .kernel import _q_of, kkt_residual
from .solve import _frictional, check_inputs, solve_statics
from .status import StaticsStatus

EQUILIBRIUM_MATCH = 1e-6  # L0 (lengths) and rad: how close Q must be to the statics from it


def _compliance(seg, forces, obs, ls, lf, out):
    n = body.n_alpha(seg)
    active, s_star = out["active"], out["contact_sigma"]
    x = _kkt_unknowns(seg, out)

    def tip(a):
        return body.tip_pose(seg, _q_of(seg, forces, a))

    def res(x_, w):  # w = [Fx, Fy, Mz]: a dead force and a couple at the tip
        ls_w = jnp.concatenate([ls, jnp.full((1,), float(body.span(seg)))])
        lf_w = jnp.concatenate([lf, w[None, :2]])
        r = kkt_residual(x_, seg, forces, obs, ls_w, lf_w, active, s_star)
        turn = jax.grad(lambda a: tip(a)[2])(x_[:n])  # d(tip heading)/d alpha
        return r.at[:n].add(w[2] * turn / body.moment_scale(seg))

    w0 = jnp.zeros(3)
    dx = -jnp.linalg.solve(jax.jacfwd(res)(x, w0), jax.jacfwd(res, argnums=1)(x, w0))
    return jax.jacfwd(tip)(x[:n]) @ dx[:n]


_compliance_jit = jit(quick(_compliance))


def compliance(
    segment, Q, forces, obstacles=(), loads=None, n_check: int = 40, model=None
) -> np.ndarray:
    """The tip compliance d(tip pose)/d(tip wrench) at the equilibrium Q, its contacts held.

    The wrench is a dead force (Fx, Fy) [N] and a couple Mz [N m] at the tip; the pose is
    (x [m], y [m], heading [rad]). Row i, column j is d pose_i / d wrench_j: m/N and m/(N m)
    in the position rows, rad/N and rad/(N m) in the heading row. The contacts of Q stay
    active and slide along their obstacles (the contact force adjusts; the active set is
    held, see :func:`solve_statics`). For conservative loads the matrix is symmetric, and its
    inverse is the tip stiffness.

    Args:
        segment: a :class:`Segment` or :class:`Arm`.
        Q: an equilibrium of ``forces`` in the global model (say ``solve_statics(...).q``); it
            is solved again from Q, and refused when the statics does not stay there.
        forces, obstacles, loads, n_check: as in :func:`solve_statics`.
        model: "contact-adapted" (default, as everywhere; a follower-force segment is
            "global") or "global". Contact-adapted: the equilibrium of Q's branch and contacts
            is solved again with each module split at its contacts
            (:func:`smoothcurve.contact.adapted.refine_statics`), and the compliance is that
            equilibrium's, which is the exact rod's to the model's resolution. ``loads`` are
            taken by the global model only.
    """
    model = model_for(model, getattr(segment, "follower_force", False))
    if _frictional(obstacles):
        raise NotImplementedError(
            "compliance holds a frictionless contact set; with friction use "
            "FrictionalEquilibrium.tip_jacobian (d tip / d forces within a stick/slip pattern)"
        )
    if model.splits_at_contacts and loads is not None:
        raise ValueError("loads are taken by the global model's compliance: model='global'")
    if model is Model.GLOBAL:
        sol = solve_statics(segment, forces, obstacles, loads=loads, q0=Q, n_check=n_check)
    else:  # the global statics finds Q's branch, the adapted one solves it again
        sol, ref = solve_statics_adapted(segment, forces, obstacles, q0=Q, n_check=n_check)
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
    forces, obs, ls, lf, _ = check_inputs(segment, forces, obstacles, loads, Q, n_check)
    if model is Model.GLOBAL:
        out = {
            "q": jnp.asarray(sol.q),
            "active": jnp.asarray(sol.contact_active),
            "contact_sigma": jnp.asarray(sol.contact_sigma),
            "contact_force": jnp.asarray(sol.contact_force),
        }
        return np.asarray(_compliance_jit(segment, forces, obs, ls, lf, out))
    if not ref.residual <= 1e-9:
        raise ValueError(
            f"the contact-adapted statics of Q's branch did not converge (residual "
            f"{ref.residual:.2g}); model='global' gives the global model's compliance"
        )
    return compliance_of(segment, ref, obs)

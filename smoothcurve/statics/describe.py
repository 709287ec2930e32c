"""The JSON layout of a shape, shared by plans and statics: body, modules, contacts, backbone.

Every plan and statics result carries ``schema`` (the layout's version), ``model`` (the model
that answers), ``modules`` (one entry per module: its shape in that model, forces and tip
pose), ``contacts`` (module, sigma, s, force, obstacle) and ``backbone`` (201 points per
module, in m), so that it can be checked from its JSON alone. A one-module result also keeps
its top-level ``forces`` (and, in the global model, ``q``). docs/json.md documents it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from ..contact import adapted as _adapted
from ..model import body, chain
from ..model.kinematics import backbone_jit, tip_pose_unchecked

BACKBONE_POINTS = 201  # per module
SCHEMA = 2  # the version of the JSON layout (docs/json.md)


def _segment_json(seg) -> dict:
    return {
        "EI": float(seg.EI),
        "k_axial": float(seg.k_axial),
        "L0": float(seg.L0),
        "d": float(seg.d),
        "n_modes": seg.n_modes,
        "follower_force": seg.follower_force,
    }


def body_json(b) -> dict:
    """``{"segment": {...}}`` for a segment, ``{"arm": {"modules": [...]}}`` for an arm."""
    if body.is_arm(b):
        return {"arm": {"modules": [_segment_json(s) for s in b.modules]}}
    return {"segment": _segment_json(b)}


def locate(b, s: float) -> tuple[int, float]:
    """(module, sigma) of an arm coordinate s (a segment's s is its sigma)."""
    if not body.is_arm(b):
        return 0, float(s)
    j, sigma = b.locate(float(s))
    return int(j), float(sigma)


def contact_json(b, s: float, force: float, obstacle: int) -> dict:
    j, sigma = locate(b, s)
    return {
        "module": j,
        "sigma": sigma,
        "s": float(s),
        "force": float(force),
        "obstacle": int(obstacle),
    }


def _forces_json(f) -> dict:
    return {"N_a1": float(f[0]), "N_a2": float(f[1])}


def module_rows(b, q, forces):
    """(Q (M, n + 1), forces (M, 2), module tip poses (M, 3)) as numpy arrays."""
    q, forces = np.asarray(q, dtype=float), np.asarray(forces, dtype=float)
    if not body.is_arm(b):
        return q[None], forces[None], np.asarray(_cache.call(tip_pose_unchecked, b, q))[None]
    _, _, p_tip, theta_tip = _cache.call(chain._frames, b, q)
    return q, forces.reshape(b.M, 2), np.column_stack([np.asarray(p_tip), np.asarray(theta_tip)])


def backbone_json(b, q) -> list:
    """BACKBONE_POINTS points [m] per module, base to tip: a list (module) of [x, y] lists."""
    sig = np.linspace(0.0, 1.0, BACKBONE_POINTS)
    s = np.concatenate([j + sig for j in range(body.n_modules(b))])
    q, s = jnp.asarray(q, dtype=float), jnp.asarray(s)
    pts = np.asarray(chain._points_jit(b, q, s) if body.is_arm(b) else backbone_jit(b, q, s))
    return pts.reshape(body.n_modules(b), BACKBONE_POINTS, 2).tolist()


def piece_tips(b, pieces) -> np.ndarray:
    """Each module's tip pose [m, m, rad] of a contact-adapted shape (the end of its last
    piece): (M, 3)."""
    arm = _adapted.piece_arm(b, pieces.module)
    Q = np.column_stack([pieces.alpha, pieces.length])
    _, _, p_tip, theta_tip = _cache.call(chain._frames, arm, Q)
    last = [int(np.flatnonzero(pieces.module == j)[-1]) for j in range(body.n_modules(b))]
    return np.column_stack([np.asarray(p_tip), np.asarray(theta_tip)])[last]


def modules_json(b, q, forces, pieces=None) -> list:
    """``modules``: per module its forces, its tip pose and its shape in the answering model:
    ``q`` (global modes and length) or, contact-adapted, ``pieces`` (each piece's arc range
    ``sigma``, ``modes`` [rad] and ``length`` [m]) and the module's ``length`` [m]."""
    if pieces is None:
        Q, F, tips = module_rows(b, q, forces)
        return [
            {"q": [float(v) for v in Q[j]], "forces": _forces_json(F[j]),
             "tip_pose": tips[j].tolist()}
            for j in range(Q.shape[0])
        ]  # fmt: skip
    M = body.n_modules(b)
    F = np.reshape(np.asarray(forces, dtype=float), (M, 2))
    tips = piece_tips(b, pieces)
    out = []
    for j, shape in enumerate(pieces.to_json(M)):
        length = float(np.sum(pieces.length[pieces.module == j]))
        out.append({"pieces": shape, "length": length, "forces": _forces_json(F[j]),
                    "tip_pose": tips[j].tolist()})  # fmt: skip
    return out


def shape_lines(b, q, forces, pieces=None) -> list:
    """The summary's lines of a shape in the answering model: per module its forces and its
    ``q`` (global) or its pieces (contact-adapted)."""
    M = body.n_modules(b)
    F = np.reshape(np.asarray(forces, dtype=float), (M, 2))
    rows = module_rows(b, q, F if M > 1 else F[0])[0] if pieces is None else None
    lines = []
    for j in range(M):
        name = f"module {j + 1} " if M > 1 else ""
        lines.append(f"{name}forces: N_a1 = {F[j, 0]:.4f} N, N_a2 = {F[j, 1]:.4f} N")
        if pieces is None:
            lines.append(f"{name}q: [" + ", ".join(f"{v:.6g}" for v in rows[j]) + "]")
            continue
        for p in np.flatnonzero(pieces.module == j):
            lo, hi = pieces.sigma[p]
            lines.append(
                f"{name}piece sigma [{lo:.4f}, {hi:.4f}]: modes ["
                + ", ".join(f"{v:.6g}" for v in pieces.alpha[p])
                + f"] rad, length {pieces.length[p]:.6g} m"
            )
    return lines


def shape_json(b, q, forces, contacts, pieces=None) -> dict:
    """The shape keys of a result (``schema`` :data:`SCHEMA`). ``contacts``: (s, force [N],
    obstacle) triples. Global model: ``modules[j].q`` (and a segment's top-level ``q``). With
    the contact-adapted model's ``pieces`` (:class:`smoothcurve.contact.adapted.Pieces`),
    ``model`` names it, every module lists its pieces (:func:`modules_json`), no global ``q``
    appears, and the backbone is the pieces'."""
    out = {"schema": SCHEMA}
    if not body.is_arm(b):
        out["forces"] = _forces_json(np.ravel(np.asarray(forces, dtype=float)))
        if pieces is None:
            out["q"] = [float(v) for v in np.asarray(q, dtype=float)]
    out["model"] = "global" if pieces is None else _adapted.MODEL
    out["modules"] = modules_json(b, q, forces, pieces)
    out["contacts"] = [contact_json(b, s, f, k) for s, f, k in contacts]
    if pieces is None:
        out["backbone"] = backbone_json(b, q)
    else:
        out["backbone"] = _adapted.points(b, pieces, BACKBONE_POINTS).tolist()
    return out


def frictional_json(b, eq) -> dict:
    """The JSON of a frictional equilibrium
    (:class:`smoothcurve.contact.friction.FrictionalEquilibrium`): status, shape (its pieces),
    contacts with ``force`` (the signed normal force [N], as without friction),
    ``friction_force`` [N] (along the backbone's tangent, positive towards the tip), ``state``
    and ``friction_used``, the tip pose, and ``friction_state`` (what ``statics --from``
    loads on from)."""
    from ..contact.friction import state_json

    M = body.n_modules(b)
    active = [(c.module + c.sigma if M > 1 else c.sigma, c.force, c.obstacle) for c in eq.active]
    forces = eq.forces if M > 1 else eq.forces[0]
    out = {
        "status": eq.status.name.lower(),
        "message": eq.message,
        "reason": eq.reason,
        **body_json(b),
        **shape_json(b, None, forces, active, eq.pieces),
        "tip_pose": [float(v) for v in eq.tip_pose],
        "residuals": {"adapted": eq.residual},
        "near_active_set_change": bool(eq.near_active_set_change),
        "load_steps": eq.steps,
    }
    out["contacts"] = [c.to_json(M) for c in eq.contacts]
    out["friction_state"] = state_json(eq)
    return out

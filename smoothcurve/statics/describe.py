"""The JSON layout of a shape, shared by plans and statics: body, modules, contacts, backbone.

Every plan and statics result carries ``schema`` (the layout's version), ``model`` (the model
that answers), ``modules`` (one entry per module: its shape in that model, forces and tip
pose), ``contacts`` (module, sigma, s, force, obstacle) and ``backbone`` (201 points per
module, in m), so that it can be checked from its JSON alone. A one-module result also keeps
its top-level ``forces`` (and, in the global model, ``q``). docs/json.md documents it.
"""

from __future__ import annotations

import numpy as np

from .._core.names import Model
from ..model import body
from ..model.shape import shape_of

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


def modules_json(shape, forces) -> list:
    """``modules``: per module its shape in the answering model (``shape``, a
    :class:`smoothcurve.model.shape.Shape`: ``q``, global modes and length, or, contact-adapted,
    ``pieces``, each piece's arc range ``sigma``, ``modes`` [rad] and ``length`` [m], and the
    module's ``length`` [m]), its forces and its tip pose."""
    M = body.n_modules(shape.body)
    F = np.reshape(np.asarray(forces, dtype=float), (M, 2))
    tips = shape.module_tips()
    return [
        {**shape.module_json(j), "forces": _forces_json(F[j]), "tip_pose": tips[j].tolist()}
        for j in range(M)
    ]


def shape_lines(shape, forces) -> list:
    """The summary's lines of a shape in the answering model: per module its forces and its
    ``q`` (global) or its pieces (contact-adapted)."""
    M = body.n_modules(shape.body)
    F = np.reshape(np.asarray(forces, dtype=float), (M, 2))
    lines = []
    for j in range(M):
        name = f"module {j + 1} " if M > 1 else ""
        lines.append(f"{name}forces: N_a1 = {F[j, 0]:.4f} N, N_a2 = {F[j, 1]:.4f} N")
        lines += shape.module_lines(j, name)
    return lines


def shape_json(shape, forces, contacts) -> dict:
    """The shape keys of a result (``schema`` :data:`SCHEMA`) for a
    :class:`smoothcurve.model.shape.Shape`. ``contacts``: (s, force [N], obstacle) triples.
    ``model`` names the answering model and every module gives its shape in it
    (:func:`modules_json`). A segment's top-level ``q`` appears only in the global model."""
    b = shape.body
    out = {"schema": SCHEMA}
    if not body.is_arm(b):
        out["forces"] = _forces_json(np.ravel(np.asarray(forces, dtype=float)))
        if shape.model is Model.GLOBAL:
            out["q"] = [float(v) for v in shape.global_q()]
    out["model"] = shape.model.value
    out["modules"] = modules_json(shape, forces)
    out["contacts"] = [contact_json(b, s, f, k) for s, f, k in contacts]
    out["backbone"] = shape.backbone(BACKBONE_POINTS).tolist()
    return out


def frictional_json(b, eq) -> dict:
    """The JSON of a frictional equilibrium
    (:class:`smoothcurve.statics.friction.FrictionalEquilibrium`): status, shape (its pieces),
    contacts with ``force`` (the signed normal force [N], as without friction),
    ``friction_force`` [N] (along the backbone's tangent, positive towards the tip), ``state``
    and ``friction_used``, the tip pose, and ``friction_state`` (what ``statics --from``
    loads on from)."""
    from .friction import state_json

    M = body.n_modules(b)
    active = [(c.module + c.sigma if M > 1 else c.sigma, c.force, c.obstacle) for c in eq.active]
    forces = eq.forces if M > 1 else eq.forces[0]
    out = {
        "status": eq.status.name.lower(),
        "message": eq.message,
        "reason": eq.reason,
        **body_json(b),
        **shape_json(shape_of(b, pieces=eq.pieces), forces, active),
        "tip_pose": [float(v) for v in eq.tip_pose],
        "residuals": {"adapted": eq.residual},
        "near_active_set_change": bool(eq.near_active_set_change),
        "load_steps": eq.steps,
    }
    out["contacts"] = [c.to_json(M) for c in eq.contacts]
    out["friction_state"] = state_json(eq)
    return out

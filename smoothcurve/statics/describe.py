"""The JSON layout of a shape, shared by plans and statics: body, modules, contacts, backbone.

Every plan and statics result carries ``model`` ("global": the report's whole-module modes),
``modules`` (one entry per module: its q, forces and tip pose), ``contacts`` (module, sigma, s,
force, obstacle) and ``backbone`` (201 points per module, in m), so that it can be checked
from its JSON alone. A one-module result also keeps its top-level ``q`` and ``forces``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from ..contact import adapted as _adapted
from ..model import body, chain
from ..model.kinematics import backbone_jit, tip_pose_unchecked

BACKBONE_POINTS = 201  # per module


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


def shape_json(b, q, forces, contacts, pieces=None) -> dict:
    """The shape keys of a result. ``contacts``: (s, force [N], obstacle) triples. With the
    contact-adapted model's ``pieces`` (:class:`smoothcurve.contact.adapted.Pieces`), ``model``
    names it,
    ``pieces`` lists each module's pieces and the backbone is theirs; ``q`` is then each module's
    global modes nearest the pieces' curvature (an L2 projection, alpha_1 the exact turn)."""
    Q, F, tips = module_rows(b, q, forces)
    out = {}
    if not body.is_arm(b):
        out["forces"] = _forces_json(F[0])
        out["q"] = [float(v) for v in Q[0]]
    out["model"] = "global" if pieces is None else _adapted.MODEL
    out["modules"] = [
        {"q": [float(v) for v in Q[j]], "forces": _forces_json(F[j]), "tip_pose": tips[j].tolist()}
        for j in range(Q.shape[0])
    ]
    out["contacts"] = [contact_json(b, s, f, k) for s, f, k in contacts]
    if pieces is None:
        out["backbone"] = backbone_json(b, q)
    else:
        out["pieces"] = pieces.to_json(body.n_modules(b))
        out["backbone"] = _adapted.points(b, pieces, BACKBONE_POINTS).tolist()
    return out

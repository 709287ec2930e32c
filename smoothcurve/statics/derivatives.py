"""Derivatives of a statics solution: implicit tangents through the KKT conditions of its
active set (jaxopt's custom_root idea), never through the iterations."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit, quick
from ..model import body
from .kernel import _q_of, _statics_jit, force_unit, kkt_residual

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
    f = out["contact_force"] / force_unit(seg)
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
        return kkt_residual(x_, *th, active, s_star)

    _, r_dot = jax.jvp(lambda th: res(x, th), (theta,), (dtheta,))
    dx = -jnp.linalg.solve(jax.jacfwd(res)(x, theta), r_dot)

    def outputs(x_, th):
        seg_, forces = th[0], th[1]
        q = _q_of(seg_, forces, x_[:n])
        return {
            "q": q,
            "tip": body.tip_pose(seg_, q),
            "contact_force": jnp.where(active, x_[n : n + K] * force_unit(seg_), 0.0),
            "contact_sigma": jnp.where(active, x_[n + K :], s_star),
        }

    return jax.jvp(outputs, (x, theta), (dx, dtheta))[1]


_implicit_tangents_jit = jit(quick(_implicit_tangents), static_argnums=3)

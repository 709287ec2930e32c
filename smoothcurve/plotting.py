"""Figures in the style of the report's Fig. 4 (matplotlib). Lengths in m, forces in N."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from ._kinematics import _backbone, _heading, _point

_backbones = jax.jit(jax.vmap(_backbone, in_axes=(None, 0, None)))


def _setup(ax, title=None):
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)


def _draw_obstacles(ax, obstacles):
    for c, r in zip(np.asarray(obstacles.centers), np.asarray(obstacles.radii), strict=True):
        ax.add_patch(plt.Circle(c, r, color="tab:red", alpha=0.35, lw=0))
        ax.add_patch(plt.Circle(c, r, fill=False, color="tab:red", lw=1))


def _pose_arrow(ax, pose, length, **kw):
    x, y, h = (float(v) for v in pose)
    end = (x + length * np.cos(h), y + length * np.sin(h))
    ax.annotate("", xy=end, xytext=(x, y), arrowprops=dict(arrowstyle="->", lw=1.8, **kw))
    ax.update_datalim([end])


def plot_plan(result, ax=None, title=None, n_points=201):
    """Fig. 4 of the report: backbone, obstacles, contact force arrows, target and tip pose."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    problem = result.problem
    seg, q = problem.segment, jnp.asarray(result.q)
    L0 = float(seg.L0)
    _draw_obstacles(ax, problem.obstacles)
    pts = np.asarray(_backbone(seg, q, jnp.linspace(0, 1, n_points)))
    ax.plot(pts[:, 0], pts[:, 1], color="black", lw=2.5, label="backbone")
    ax.plot([0], [0], "ks", ms=6)
    fmax = float(problem.contact_force_max)
    for k in result.contacts:
        p = np.asarray(_point(seg, q, k.sigma))
        phi = float(_heading(seg, q, k.sigma))
        vec = k.force * np.array([np.sin(phi), -np.cos(phi)]) / fmax * 0.3 * L0
        ax.annotate(
            "", xy=p, xytext=p - vec, arrowprops=dict(arrowstyle="->", color="tab:blue", lw=2)
        )
        ax.plot(*p, "o", color="tab:blue", ms=5)
        ax.text(*(p - vec), f" {abs(k.force):.2f} N", color="tab:blue", fontsize=8)
    _pose_arrow(ax, problem.target, 0.15 * L0, color="tab:red")
    ax.plot(*np.asarray(problem.target[:2]), "o", color="tab:red", ms=7, mfc="none", label="target")
    _pose_arrow(ax, result.tip_pose, 0.12 * L0, color="black")
    status = result.status.name.lower()
    _setup(
        ax,
        title
        or f"{status}: tip error {result.position_error:.1e} m, {result.heading_error:.1e} rad",
    )
    ax.legend(loc="best", fontsize=8)
    return ax


def plot_comparison(free_result, contact_result):
    """Side by side: the contact-free plan (report Fig. 4a) and the contact-using plan."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    plot_plan(
        free_result,
        axes[0],
        title=f"contact off: {free_result.status.name.lower()}, "
        f"tip error {free_result.position_error:.2e} m",
    )
    plot_plan(
        contact_result,
        axes[1],
        title=f"contact on: {contact_result.status.name.lower()}, "
        f"tip error {contact_result.position_error:.2e} m",
    )
    fig.tight_layout()
    return fig


def plot_starts(result, ax=None, n_points=101):
    """Every start's final backbone: solved (green) and not solved (grey)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    problem = result.problem
    seg = problem.segment
    _draw_obstacles(ax, problem.obstacles)
    qs = jnp.asarray(result.starts["q"])
    pts = np.asarray(_backbones(seg, qs, jnp.linspace(0, 1, n_points)))
    solved = result.starts["status"] == 0
    for p, ok in zip(pts, solved, strict=True):
        ax.plot(
            p[:, 0],
            p[:, 1],
            color="tab:green" if ok else "0.6",
            lw=1.2 if ok else 0.8,
            alpha=0.8 if ok else 0.5,
        )
    ax.plot([], [], color="tab:green", label=f"solved ({int(solved.sum())})")
    ax.plot([], [], color="0.6", label=f"not solved ({int((~solved).sum())})")
    _pose_arrow(ax, problem.target, 0.15 * float(seg.L0), color="tab:red")
    _setup(ax, f"{result.n_starts} starts")
    ax.legend(loc="best", fontsize=8)
    return ax


def plot_statics(segment, solution, obstacles, ax=None, title=None, n_points=201):
    """A forward-statics equilibrium: backbone, obstacles and contact points."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    q = jnp.asarray(solution.q)
    pts = np.asarray(_backbone(segment, q, jnp.linspace(0, 1, n_points)))
    ax.plot(pts[:, 0], pts[:, 1], "-", color="black", lw=2)
    _draw_obstacles(ax, obstacles)
    for s, _, _ in solution.contacts:
        ax.plot(*np.asarray(_point(segment, q, s)), "o", color="tab:blue", ms=5)
    _setup(ax, title or f"statics: {solution.status.name.lower()}")
    return ax

"""Figures in the style of the report's Fig. 4 (matplotlib). Lengths in m, forces in N."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as MplPolygon

from ._core.jit import jit
from .contact.shapes import gaps, obstacle_size
from .model import body
from .model.shape import shape_of

_backbones = jit(jax.vmap(body.points, in_axes=(None, 0, None)))
_point_heading = jit(lambda b, q, s: (body.point(b, q, s), body.heading(b, q, s)))
_gaps_at = jit(jax.vmap(gaps, in_axes=(None, 0)))
_SHADES = ("black", "0.45")  # modules alternate between these, base to tip


def _draw_backbone(ax, shape, n_points, lw=2.5, label="backbone"):
    """The backbone of a :class:`smoothcurve.model.shape.Shape`, each module in its shade, the
    couplings marked by short bars."""
    seg = shape.body
    M = body.n_modules(seg)
    pts = shape.backbone(n_points)
    for j in range(M):
        ax.plot(
            pts[j, :, 0],
            pts[j, :, 1],
            color=_SHADES[j % 2],
            lw=lw,
            label=label if j == 0 else (f"modules (alternate shades, {M})" if j == 1 else None),
        )
    for j in range(1, M):  # couplings: a bar across the backbone at each joint
        p, t = pts[j, 0], pts[j, 1] - pts[j, 0]
        h = np.arctan2(t[1], t[0])
        n = 0.03 * float(body.length_scale(seg)) * np.array([-np.sin(h), np.cos(h)])
        ax.plot(*np.stack([p - n, p + n]).T, color="tab:orange", lw=2.5)
    if M > 1:
        ax.plot([], [], color="tab:orange", lw=2.5, label="couplings")


def _setup(ax, title=None):
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)


def _outline(obstacles, k, n=240):
    """Boundary points (n, 2) [m] of bounded obstacle k: along rays from its centre (inside a
    convex shape), where the signed distance crosses 0 (bisection)."""
    c = np.asarray(obstacles.centers[k])
    u = np.linspace(0.0, 2.0 * np.pi, n)
    rays = np.stack([np.cos(u), np.sin(u)], axis=1)
    lo, hi = np.zeros(n), np.full(n, float(obstacle_size(obstacles)[k]) * 1.01 + 1e-12)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        out = np.asarray(_gaps_at(obstacles, jnp.asarray(c + mid[:, None] * rays)))[:, k] > 0.0
        lo, hi = np.where(out, lo, mid), np.where(out, mid, hi)
    return c + hi[:, None] * rays


def _draw_obstacles(ax, obstacles):
    for k in range(obstacles.count):
        if obstacles.kind(k) == "halfplane":  # drawn without moving the view: add_artist
            p0, n = np.asarray(obstacles.centers[k]), np.asarray(obstacles.normals[k])
            t, big = np.array([-n[1], n[0]]), 1e3
            quad = [p0 - big * t, p0 + big * t, p0 + big * t - big * n, p0 - big * t - big * n]
            ax.add_artist(MplPolygon(quad, color="tab:red", alpha=0.35, lw=0))
            ax.axline(p0, p0 + t, color="tab:red", lw=1)
            continue
        pts = _outline(obstacles, k)
        ax.add_patch(MplPolygon(pts, color="tab:red", alpha=0.35, lw=0))
        ax.add_patch(MplPolygon(pts, fill=False, color="tab:red", lw=1))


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
    seg, shape = problem.segment, result.shape
    L0 = float(body.length_scale(seg))
    _draw_obstacles(ax, problem.obstacles)
    _draw_backbone(ax, shape, n_points)
    ax.plot([0], [0], "ks", ms=6)
    fmax = float(problem.contact_force_max)
    for k in result.contacts:
        p, phi = shape.pose(k.module, k.sigma)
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
    adapted = getattr(result, "adapted_starts", None)
    if adapted is not None:  # the starts of the contact-adapted model: their pieces
        from .contact.adapted import refined_of

        n = max(2, n_points // body.n_modules(seg))
        pts = [shape_of(seg, pieces=refined_of(adapted, i).pieces).backbone(n).reshape(-1, 2)
               for i in range(result.n_starts)]  # fmt: skip
    else:
        qs = jnp.asarray(result.starts["q"])
        s = jnp.linspace(0.0, body.span(seg), n_points)
        pts = np.asarray(_backbones(seg, qs, s))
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
    _pose_arrow(ax, problem.target, 0.15 * float(body.length_scale(seg)), color="tab:red")
    _setup(ax, f"{result.n_starts} starts ({getattr(result, 'model', 'global')} model)")
    ax.legend(loc="best", fontsize=8)
    return ax


def plot_statics(segment, solution, obstacles, ax=None, title=None, n_points=201, adapted=None):
    """A forward-statics equilibrium: backbone, obstacles and contact points; with ``adapted``
    (the contact-adapted :class:`smoothcurve.contact.adapted.Refined`), its shape instead."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    shape = shape_of(segment, solution.q, None if adapted is None else adapted.pieces)
    _draw_backbone(ax, shape, n_points, lw=2)
    _draw_obstacles(ax, obstacles)
    for s, _, _ in solution.contacts if adapted is None else adapted.contacts:
        ax.plot(*shape.pose(*_module_sigma(segment, s))[0], "o", color="tab:blue", ms=5)
    _setup(ax, title or f"statics: {solution.status.name.lower()}")
    return ax


_STATE_COLOURS = {"stick": "tab:green", "slip": "tab:red"}


def plot_frictional(segment, eq, obstacles, ax=None, title=None, n_points=201):
    """A frictional equilibrium (:class:`smoothcurve.statics.friction.FrictionalEquilibrium`):
    its pieces' backbone, the obstacles, and at each contact the total force F = f_n n + f_t t
    as an arrow coloured by the contact's state (green stick, red slip)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    _draw_backbone(ax, shape_of(segment, pieces=eq.pieces), n_points, lw=2)
    _draw_obstacles(ax, obstacles)
    L0 = float(body.length_scale(segment))
    scale = max([abs(c.force) + abs(c.friction_force) for c in eq.active] + [1e-300])
    for c in eq.active:
        phi = c.heading
        F = c.force * np.array([np.sin(phi), -np.cos(phi)])
        F = F + c.friction_force * np.array([np.cos(phi), np.sin(phi)])
        vec = F / scale * 0.3 * L0
        colour = _STATE_COLOURS[c.state]
        ax.plot(*c.point, "o", color=colour, ms=5, label=c.state)
        ax.annotate(
            "", xy=c.point, xytext=c.point - vec,
            arrowprops=dict(arrowstyle="->", color=colour, lw=1.5),
        )  # fmt: skip
    _setup(ax, title or f"statics with friction: {eq.status.name.lower()}")
    return ax


def _module_sigma(seg, s):
    j = min(int(s), body.n_modules(seg) - 1)
    return j, s - j


def _contact_arrows(ax, seg, q, contacts, fmax, L0, color="tab:blue"):
    for k in contacts:
        p, phi = (np.asarray(v) for v in _point_heading(seg, q, k.s))
        vec = k.force * np.array([np.sin(phi), -np.cos(phi)]) / fmax * 0.3 * L0
        ax.annotate("", xy=p, xytext=p - vec, arrowprops=dict(arrowstyle="->", color=color, lw=1.5))


def _state_legend(ax):
    """Legend entries of the contacts' states (the colours of :data:`_STATE_COLOURS`)."""
    for state, colour in _STATE_COLOURS.items():
        ax.plot([], [], "o", color=colour, ms=5, label=f"contact: {state} ({colour[4:]})")


def _frictional_contacts(ax, eq, scale, L0, ms=4):
    """A frictional step's touching contacts: a dot at each and the total force
    F = f_n n + f_t t [N] as an arrow, coloured by the contact's state."""
    for c in eq.active:
        phi = c.heading
        F = c.force * np.array([np.sin(phi), -np.cos(phi)])
        F = F + c.friction_force * np.array([np.cos(phi), np.sin(phi)])
        vec = F / scale * 0.3 * L0
        colour = _STATE_COLOURS[c.state]
        ax.plot(*c.point, "o", color=colour, ms=ms)
        ax.annotate(
            "", xy=c.point, xytext=c.point - vec,
            arrowprops=dict(arrowstyle="->", color=colour, lw=1.2),
        )  # fmt: skip


def _frictional_backbones(result, n_points):
    """Every step's backbone [m] of a frictional trajectory, from its pieces: (K + 1, N, 2)."""
    seg = result.problem.segment
    n = max(2, n_points // body.n_modules(seg))
    return np.stack([shape_of(seg, pieces=p).backbone(n).reshape(-1, 2) for p in result.pieces])


def plot_trajectory(result, ax=None, title=None, n_points=101, every=1):
    """A filmstrip of a :class:`TrajectoryResult`: every ``every``-th step's backbone coloured
    by step (viridis, start dark), the obstacles, each step's contact forces and the target.
    With friction (``result.equilibria``) the backbones are the steps' pieces and each
    contact's dot and total force (normal and friction) are coloured by its state: green
    stick, red slip (said so in the legend)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    problem = result.problem
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    _draw_obstacles(ax, problem.obstacles)
    K = result.n_steps
    steps = sorted(set(range(0, K + 1, every)) | {K})
    frictional = getattr(result, "equilibria", None) is not None
    if frictional:
        pts = _frictional_backbones(result, n_points)[steps]
        scale = max([abs(c.force) + abs(c.friction_force)
                     for k in steps for c in result.equilibria[k].active] + [1e-300])  # fmt: skip
    else:
        s = jnp.linspace(0.0, body.span(seg), n_points)
        pts = np.asarray(_backbones(seg, jnp.asarray(result.q[steps]), s))
    cmap = plt.get_cmap("viridis")
    for k, p in zip(steps, pts, strict=True):
        color = cmap(k / max(K, 1))
        ax.plot(p[:, 0], p[:, 1], color=color, lw=2.2 if k == K else 1.0)
        if frictional:
            _frictional_contacts(ax, result.equilibria[k], scale, L0)
            continue
        _contact_arrows(ax, seg, jnp.asarray(result.q[k]), result.contacts[k],
                        float(problem.contact_force_max), L0, color=color)  # fmt: skip
    if frictional:
        _state_legend(ax)
    ax.plot([0], [0], "ks", ms=6)
    _pose_arrow(ax, problem.target, 0.15 * L0, color="tab:red")
    ax.plot(*np.asarray(problem.target[:2]), "o", color="tab:red", ms=7, mfc="none", label="target")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, K))
    ax.figure.colorbar(sm, ax=ax, label="step", shrink=0.8)
    _setup(ax, title or f"{result.status.name.lower()}: {K} steps")
    ax.legend(loc="best", fontsize=8)
    return ax


def plot_schedule(result, ax=None, area=None, units="psi"):
    """The actuator forces [N] (or, with a piston ``area`` [m^2], pressures in ``units``)
    against the step, one line per actuator."""
    from .io.config import pressure_to_pa

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    M = body.n_modules(result.problem.segment)
    F = np.asarray(result.forces, dtype=float).reshape(-1, M, 2)
    areas = np.ones(M) if area is None else np.broadcast_to(np.asarray(area, float), (M,))
    scale = 1.0 if area is None else pressure_to_pa(1.0, units)
    steps = np.arange(F.shape[0])
    for j in range(M):
        for i, style in ((0, "-"), (1, "--")):
            name = f"{'N_a' if area is None else 'P'}{i + 1}" + (
                f" module {j + 1}" if M > 1 else ""
            )
            ax.plot(steps, F[:, j, i] / areas[j] / scale, style, marker=".", label=name)
    ax.set_xlabel("step")
    ax.set_ylabel("force [N]" if area is None else f"pressure [{units}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("schedule", fontsize=10)
    return ax


def animation_frames(result, n_points=101) -> np.ndarray:
    """Every step's backbone [m]: (K + 1, n_points, 2), the frames of the animation (with
    friction, the steps' pieces: about n_points points)."""
    if getattr(result, "equilibria", None) is not None:
        return _frictional_backbones(result, n_points)
    seg = result.problem.segment
    s = jnp.linspace(0.0, body.span(seg), n_points)
    return np.asarray(_backbones(seg, jnp.asarray(result.q), s))


def animate_trajectory(result, path, fps=4, n_points=101):
    """Write a GIF of the steps (matplotlib's FuncAnimation with the Pillow writer). With
    friction each frame also shows the step's contacts, coloured by state (green stick, red
    slip, said so in the legend), and names their states in the title."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from .io.files import check_writable

    check_writable(path, "animation")
    frames = animation_frames(result, n_points)
    problem = result.problem
    fig, ax = plt.subplots(figsize=(5, 5))
    _draw_obstacles(ax, problem.obstacles)
    ax.plot([0], [0], "ks", ms=6)
    L0 = float(body.length_scale(problem.segment))
    _pose_arrow(ax, problem.target, 0.15 * L0, color="tab:red")
    lo, hi = frames.reshape(-1, 2).min(axis=0), frames.reshape(-1, 2).max(axis=0)
    pad = 0.1 * L0
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    (line,) = ax.plot([], [], color="black", lw=2.5)
    text = ax.set_title("")
    eqs = getattr(result, "equilibria", None)
    if eqs is not None:
        dots = ax.scatter(np.zeros(0), np.zeros(0), s=30, zorder=3)
        _state_legend(ax)
        ax.legend(loc="best", fontsize=8)

    def draw(k):
        line.set_data(frames[k, :, 0], frames[k, :, 1])
        f = np.ravel(result.forces[k])
        label = f"step {k}: forces " + ", ".join(f"{v:.1f}" for v in f) + " N"
        if eqs is None:
            text.set_text(label)
            return line, text
        active = eqs[k].active
        dots.set_offsets(np.reshape([c.point for c in active], (-1, 2)))
        dots.set_color([_STATE_COLOURS[c.state] for c in active])
        text.set_text(label + "\n" + ("contacts: " + ", ".join(c.state for c in active)
                                      if active else "no contact"))  # fmt: skip
        return line, text, dots

    anim = FuncAnimation(fig, draw, frames=frames.shape[0], blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path

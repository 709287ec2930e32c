"""A planning problem (report eq. 2): the arm, the target, the obstacles, the bounds and the
cost weights, and the status every start and plan carries."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from .._compile import cache as _cache
from .._core.jit import device_array
from .._core.results import RESULTS
from .._core.tolerances import Tolerances
from .._core.validate import check_finite, is_concrete
from ..contact.shapes import Obstacles, check_base_outside, check_resolvable, gaps
from ..model import body


@dataclasses.dataclass(frozen=True)
class Weights:
    """Cost weights (report eq. 2), applied to the scaled quantities (a pytree).

    cost = R |u|^2 + e^T diag(Q) e + Q_c sum (gap_i / L0)^2 + beta_1 sum y_i^2
           + beta_2 sum (1 - lambda_i / contact_force_max)^2

    with u = forces / force_max and e = [dx / L0, dy / L0, wrapped dheading]. The report's
    proximity term |P_o - P_c|^2 is measured here by the gap, whose minimum is at contact rather
    than at the obstacle's centre, and its linear reward -beta_2 F_c and slack cost beta_1 y are
    squared so that the subproblem stays a sum of squares. Q_c, beta_1 and beta_2 only act in the
    first stage: they steer the starts towards contact, and are off when the answer is polished.
    """

    R: float = 1e-4
    Q: tuple = (1e2, 1e2, 1e1)
    Q_c: float = 1e-1
    beta1: float = 1e2
    beta2: float = 1e-2


jax.tree_util.register_dataclass(
    Weights, data_fields=["R", "Q", "Q_c", "beta1", "beta2"], meta_fields=[]
)


@dataclasses.dataclass(frozen=True)
class PlanningProblem:
    """A shape-planning problem: reach ``target`` with a segment or an arm among obstacles.

    Attributes:
        segment: the :class:`Segment`, or an :class:`Arm` of M modules.
        target: desired tip pose [x (m), y (m), heading (rad)].
        obstacles: :class:`Obstacles` (zero or more circles).
        force_max: upper bound on each actuator force [N]; 0 <= N_a1, N_a2 <= force_max. For
            an arm, one value for all modules or one per module (M,).
        contact_force_max: bound on each contact force magnitude [N].
        n_contacts: number of contact points (static).
        n_check: check points along the backbone for non-penetration during the solve (static);
            an arm of M modules gets ceil(n_check / M) on each module.
        weights: :class:`Weights`.
    """

    segment: object  # Segment | Arm
    target: jax.Array
    obstacles: Obstacles
    force_max: float = 60.0
    contact_force_max: float = 20.0
    n_contacts: int = 1
    n_check: int = 20
    weights: Weights = Weights()

    def __post_init__(self):
        if not is_concrete((self.target, self.force_max, self.contact_force_max)):
            return  # rebuilt inside a trace (pytree unflatten): validated when it was made
        target = device_array(self.target, np.float64)
        if target.shape != (3,):
            raise ValueError(f"target must be [x, y, heading], got shape {target.shape}")
        check_finite("target", target)
        object.__setattr__(self, "target", target)
        if not isinstance(self.obstacles, Obstacles):
            object.__setattr__(self, "obstacles", Obstacles.from_list(self.obstacles))
        seg = body.check_body(self.segment)
        fmax = np.asarray(self.force_max, dtype=float)
        if fmax.shape not in ((), (body.n_modules(seg),)):
            raise ValueError(
                f"force_max must be one number or one per module ({body.n_modules(seg)},), got "
                f"shape {fmax.shape}"
            )
        if body.is_arm(seg):
            object.__setattr__(self, "force_max", device_array(np.broadcast_to(fmax, (seg.M,))))
        for name in ("force_max", "contact_force_max"):
            v = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ValueError(f"{name} must be finite and > 0 N, got {v!r}")
        for name in ("n_contacts", "n_check"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        L0 = float(body.length_scale(seg))
        check_base_outside(self.obstacles)
        check_resolvable(self.obstacles, L0)
        if self.obstacles.count:
            tip = np.asarray(target)[:2]
            inside = np.asarray(_cache.call(gaps, self.obstacles, tip))
            for i, g in enumerate(inside):
                if g < -Tolerances().penetration * L0:  # on the surface is fine
                    raise ValueError(
                        f"the target tip position ({tip[0]:.4g}, {tip[1]:.4g})"
                        f" m lies inside obstacle {i} ({-g:.3g} m deep): no arm can reach it"
                    )
        # the tip can be no farther than the longest length the actuators allow
        L0s, k_axial = np.asarray(seg.L0), np.asarray(seg.k_axial)
        with np.errstate(over="ignore", divide="ignore"):  # a tiny k_axial: no length limit
            L_max = float(np.sum(L0s + 2.0 * np.asarray(self.force_max) / k_axial))
        reach = float(np.linalg.norm(np.asarray(target)[:2]))
        if reach > L_max:
            raise ValueError(
                f"target is {reach:.4g} m from the base, farther than the longest length the "
                f"arm can have ({L_max:.4g} m = L0 + 2 force_max / k_axial): unreachable"
            )

    @property
    def key(self) -> tuple:
        """The static shape of the problem: problems with equal keys share one compile."""
        seg = self.segment
        return (
            body.n_modules(seg),
            seg.n_modes,
            seg.n_nodes,
            seg.follower_force,
            self.n_contacts,
            self.n_check,
            self.obstacles.count,
        )


jax.tree_util.register_dataclass(
    PlanningProblem,
    data_fields=["segment", "target", "obstacles", "force_max", "contact_force_max", "weights"],
    meta_fields=["n_contacts", "n_check"],
)


PlanStatus = RESULTS  # a plan's name of the package's result codes

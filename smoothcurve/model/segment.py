"""The physical parameters of one bending segment."""

from __future__ import annotations

import dataclasses

import jax

from .._core.validate import check_positive, is_concrete
from .basis import default_nodes


@dataclasses.dataclass(frozen=True)
class Segment:
    """One planar bending segment of a soft continuum arm (a frozen pytree).

    Attributes:
        EI: bending stiffness [N m^2], > 0.
        k_axial: axial stiffness [N/m], > 0 (k_axial = E A_eff / L0 for a uniform bar; model.md §2).
        L0: rest length [m], > 0.
        d: actuator moment arm [m], > 0; M_a = d (N_a2 - N_a1) [N m].
        n_modes: number of shifted-Legendre curvature modes (static; n_modes = 1 is constant
            curvature). Default 3, as in the report.
        n_nodes: Gauss–Legendre nodes for the position integral on [0, sigma] (static).
            Default ``8 + 4 n_modes``, which keeps positions within 1e-12 L for |alpha_k| <= 2 pi.
        follower_force: the axial-load variant (static). False (default): the report's main-text
            model, where the actuators' net force N_a only sets the length. True: the report's
            Appendix C, where N_a also acts on the tip as a follower force along the tip tangent.

    EI, k_axial, L0 and d are data leaves, so new values do not recompile a jitted function;
    the three static fields fix array shapes and code paths.
    """

    EI: float = 1.0
    k_axial: float = 300.0
    L0: float = 1.0
    d: float = 0.05
    n_modes: int = 3
    n_nodes: int | None = None
    follower_force: bool = False

    def __post_init__(self):
        if not isinstance(self.n_modes, int) or isinstance(self.n_modes, bool) or self.n_modes < 1:
            raise ValueError(f"n_modes must be an integer >= 1, got {self.n_modes!r}")
        if self.n_nodes is None:
            object.__setattr__(self, "n_nodes", default_nodes(self.n_modes))
        elif (
            not isinstance(self.n_nodes, int) or isinstance(self.n_nodes, bool) or self.n_nodes < 1
        ):
            raise ValueError(f"n_nodes must be an integer >= 1, got {self.n_nodes!r}")
        if not isinstance(self.follower_force, bool):
            raise ValueError(f"follower_force must be True or False, got {self.follower_force!r}")
        for name in ("EI", "k_axial", "L0", "d"):
            value = getattr(self, name)
            if is_concrete(value):
                check_positive(f"Segment.{name}", value)

    def replace(self, **changes) -> Segment:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(
    Segment,
    data_fields=["EI", "k_axial", "L0", "d"],
    meta_fields=["n_modes", "n_nodes", "follower_force"],
)

"""What "solved" means, measured in the units of the problem (one definition for every verdict).

A verdict must not depend on the size of the arm: the planner's solver works on scaled
quantities, so the checks of its answers do too. The units are

- lengths in L0 [m];
- moments (the equilibrium residual) in EI / L0 [N m];
- contact forces in the contact-force bound of a plan [N], or in EI / L0^2 [N] where there is
  none (the forward statics).

Scaling lengths by a and forces by b (EI by a^2 b, k_axial by b / a) leaves every verdict as it
is.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """What "solved" means; every field is relative to the problem's own units (module doc).

    Attributes:
        position: tip position error / L0.
        heading: tip heading error [rad] (wrapped).
        equilibrium: max |equilibrium residual| / (EI / L0).
        penetration: the deepest penetration of any obstacle along the whole backbone / L0 (the
            exact check of :func:`smoothcurve.contact.shapes.min_gap`).
        contact_force: a contact is active when |f| exceeds this fraction of the force unit
            (the contact-force bound of a plan); a smaller force is reported as inactive, with
            force 0, and the equilibrium must hold without it.
        contact_gap: |gap| / L0 at the arc of an active contact: it must sit on its obstacle.
        contact_angle: largest angle [rad] between an active contact force and the outward
            normal of its obstacle (this is also the tangency: the backbone normal is the
            obstacle's normal only where the backbone is tangent to it).
        verify_position: the forward statics of a plan's forces must settle within this / L0 of
            the planned tip for the verification to hold.
        dense_points: backbone samples of the non-penetration check before refinement.
    """

    position: float = 1e-3
    heading: float = 1e-2
    equilibrium: float = 1e-8
    penetration: float = 1e-9
    contact_force: float = 1e-10
    contact_gap: float = 1e-8
    contact_angle: float = 1e-6
    verify_position: float = 1e-6
    dense_points: int = 1001

    def __post_init__(self):
        for field in dataclasses.fields(self):
            v = getattr(self, field.name)
            if field.name == "dense_points":
                if not isinstance(v, int) or isinstance(v, bool) or v < 2:
                    raise ValueError(
                        f"the dense check needs an integer n_points >= 2, got dense_points={v!r}"
                    )
            elif not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise ValueError(f"Tolerances.{field.name} must be a number > 0, got {v!r}")

"""The exact rod's entry point, :func:`exact_rod`: the frictionless solve
(:mod:`smoothcurve.reference.solve`) or, with friction, the load steps of
:mod:`smoothcurve.reference.friction`. The method is described in
:mod:`smoothcurve.reference`."""

from __future__ import annotations

import numpy as np

from .friction import friction_solve
from .rod import RodSolution, _make_rod
from .solve import (
    _solution,
    _solve,
    check_method,
    check_samples,
    check_steps,
    friction_array,
    solve_or_give_up,
)


def exact_rod(
    lengths,
    EI,
    couples,
    obstacles=(),
    loads=(),
    n_samples: int = 2001,
    guess: RodSolution | None = None,
    method: str = "taylor",
    friction=0.0,
    previous: RodSolution | None = None,
    steps: int = 20,
) -> RodSolution:
    """Equilibrium of the exact inextensible Kirchhoff rod with contact (model.md §11), without
    or with Coulomb friction.

    The rod is clamped at the origin heading +x. See the docstring of
    :mod:`smoothcurve.reference` for the model, the contact law and the method.

    Args:
        lengths: module lengths L_j [m], base to tip: a number (one module) or a sequence.
        EI: bending stiffness EI_j [N m^2] of each module (a number applies to all modules).
        couples: actuator couple M_a,j [N m] of each module, acting within that module
            (between its base and its tip plate); positive bends counter-clockwise (+y).
        obstacles: a sequence of circles, ``(centre (2,) [m], radius [m])``, a dict
            ``{"type": "circle", "center": [x, y], "radius": r}`` or an object with ``center``
            and ``radius``; and half-planes (walls), ``{"type": "halfplane", "point": [x, y],
            "normal": [nx, ny]}`` or an object with ``point`` [m] and ``normal`` (towards the
            free side, normalised here). None may contain or touch the base.
        loads: dead point loads, a sequence of ``(s [m] from the base, [Fx, Fy] [N])``.
        n_samples: number of uniform samples of the returned shape (>= 2).
        guess: a previous :class:`RodSolution` to start from (its base moment and contacts),
            e.g. for a nearby problem; without it the solve starts from the contact-free rod.
            Unused with friction (the load path's equilibria are the starts there).
        method: ``"taylor"`` (default) or ``"dop853"``: the integrator of the pieces of
            constant internal force (see :mod:`smoothcurve.reference`).
        friction: the Coulomb coefficient mu >= 0 [-], one number for all obstacles or one
            per obstacle. With mu = 0 everywhere the solve is the frictionless one.
        previous: with friction, the :class:`RodSolution` of the previous load step (solved
            for the same obstacles): this call is one load step from it, along the linear
            interpolation of lengths, couples and loads. Without it, the load path is the
            ramp from rest (couples and loads scaled by lambda from 0 to 1, lengths fixed) in
            ``steps`` equal steps. Without friction it only serves as ``guess``.
        steps: the number of equal steps of the ramp from rest (>= 1), with friction and no
            ``previous``.

    Returns:
        A :class:`RodSolution`. Check ``converged``: False means the shooting, the active set
        or the stick/slip pattern failed, or that the result pulls or penetrates.

    Raises:
        ValueError: for non-positive or non-finite lengths or EI, non-finite couples, loads
            off the rod, malformed obstacles or loads, an obstacle that contains the base,
            n_samples < 2, an unknown method, a negative, non-finite or miscounted friction,
            steps < 1 or a ``previous`` that does not fit the rod.
    """
    rod = _make_rod(lengths, EI, couples, obstacles, loads)
    check_method(method)
    n_samples = check_samples(n_samples)
    steps = check_steps(steps)
    mu = friction_array(friction, rod.radii.size)
    n_check = max(n_samples, 2001)

    if guess is not None and not isinstance(guess, RodSolution):
        raise ValueError(f"guess must be a RodSolution or None, got {type(guess).__name__}")
    if previous is not None and not isinstance(previous, RodSolution):
        raise ValueError(f"previous must be a RodSolution or None, got {type(previous).__name__}")
    if np.any(mu > 0):
        out = friction_solve(rod, mu, previous, steps, method, n_check)
    else:
        if guess is None and previous is not None:
            guess = previous
        out = solve_or_give_up(lambda: _solve(rod, guess, method, n_check), rod, method)
    return _solution(rod, out, method, n_samples, n_check, mu)

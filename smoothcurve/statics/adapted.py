"""Statics in the contact-adapted model: the global model finds the branch and its contacts,
and the pieces split at those contacts solve the same forces again."""

from __future__ import annotations

import numpy as np

from ..contact.adapted import refine_statics
from ..contact.shapes import Obstacles
from ..model import body
from .describe import locate
from .solve import solve_statics


def solve_statics_adapted(b, forces, obstacles=(), q0=None, n_check: int = 40):
    """The static equilibrium of ``forces`` [N] in the contact-adapted model.

    :func:`smoothcurve.solve_statics` (the global model) finds the branch and its contacts;
    the adapted model then solves the same forces from there, each module split at those
    contacts. Returns (the global :class:`StaticsSolution`, the adapted :class:`Refined`);
    ``Refined.residual`` says whether the second solve converged (about 1e-15 when it did).
    """
    obstacles = obstacles if isinstance(obstacles, Obstacles) else Obstacles.from_list(obstacles)
    sol = solve_statics(b, forces, obstacles, q0=q0, n_check=n_check)
    contacts = [(*locate(b, s), f, k) for s, f, k in sol.contacts]
    F = np.reshape(np.asarray(forces, dtype=float), (body.n_modules(b), 2))
    return sol, refine_statics(b, F, obstacles, sol.q, contacts)

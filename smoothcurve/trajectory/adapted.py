"""Trajectories in the contact-adapted model (:mod:`smoothcurve.contact.adapted`).

The global model's schedules find the path: which side of each obstacle, and when contacts
come and go. A schedule of the global model is then carried into the adapted model:

1. its last step is refined into the adapted plan of the target (:func:`refine_plan`), whose
   forces F_a differ a little from the global last step's F_K;
2. the difference is spread over the steps, F'_k = F_k + (k / K) (F_a - F_K), clipped to the
   actuators' range, so that each step moves by about as much as before;
3. every step 0 < k < K is the adapted equilibrium of F'_k: the global statics from the
   global step's shape finds the branch and the contacts, and the pieces split at those
   contacts solve F'_k again (:func:`refine_statics`); step K is the adapted plan itself;
4. the executability check follows the schedule with the adapted statics: for every k >= 1,
   :func:`solve_statics_adapted` of F'_k started from step k - 1 (the global statics finds the
   branch and the contacts, the pieces split there solve it again) must converge, be stable
   and land on step k within ``Tolerances.verify_position`` of the rest length.

The exact elastic rod (:func:`smoothcurve.reference.exact_rod`) may then be applied at every
step: its tip deviation from the step's tip, the largest over the steps, and the step where it
occurs.

Lengths in m, forces in N.
"""

from __future__ import annotations

import numpy as np

from .._core.names import one_line
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..model import body
from ..model.pieces import points as pieces_points
from ..planning.plan import adapted_status
from ..planning.problem import PlanningProblem, PlanStatus
from ..planning.result import contacts_of
from ..planning.verify import exact_rod_at
from ..statics.describe import locate
from ..statics.status import StaticsStatus
from .executability import follow, prefetch_follow, verification_of

BACKBONE_SAMPLES = 41  # per module, for the deviation between two shapes


def _inputs(contacts) -> list:
    """(module, sigma, force [N], obstacle) of each :class:`Contact`."""
    return [(c.module, c.sigma, c.force, c.obstacle) for c in contacts]


def pieces_deviation(b, a, c) -> float:
    """The largest distance [m] between the backbones of two :class:`Pieces`."""
    pa = pieces_points(b, a, BACKBONE_SAMPLES)
    pc = pieces_points(b, c, BACKBONE_SAMPLES)
    return float(np.max(np.linalg.norm(pa - pc, axis=-1)))


def adapt_schedule(
    problem: PlanningProblem,
    forces,
    q,
    contacts,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    n_check: int = 40,
    rate: float | None = None,
) -> dict:
    """Carry a schedule of the global model (``forces``, ``q``, ``contacts``: K + 1 steps,
    step 0 the start) into the contact-adapted model (module docstring, steps 1–4).

    Returns a dict: ``status`` (a :class:`PlanStatus` of the schedule in the adapted model:
    SOLVED when every step holds and the last reaches the target), ``reason``, and, when the
    adapted plan of the last step exists, ``forces`` (K + 1, ...) [N], ``refined`` (one
    :class:`Refined` a step), ``contacts`` (per step, :class:`Contact` lists),
    ``position_error`` [m], ``heading_error`` [rad] and ``verification`` (a
    :class:`TrajectoryVerification` of the adapted statics along it, or None when a step does
    not hold in the model).
    """
    seg = problem.segment
    forces = np.asarray(forces, dtype=float)
    K = forces.shape[0] - 1
    last = _adapted.refine_plan(problem, q[-1], forces[-1], _inputs(contacts[-1]))
    status, pos, head = adapted_status(problem, last, tolerances)
    if status not in (PlanStatus.SOLVED, PlanStatus.NOT_REACHED):
        return dict(status=status, reason=f"the adapted plan of the last step: {status.message}")
    fmax = np.broadcast_to(
        np.asarray(problem.force_max, dtype=float).reshape(-1, 1), last.forces.shape
    ).reshape(forces.shape[1:])
    delta = last.forces.reshape(forces.shape[1:]) - forces[-1]
    ramp = np.arange(K + 1).reshape((-1,) + (1,) * (forces.ndim - 1)) / K
    corrected = np.clip(forces + ramp * delta, 0.0, fmax)
    corrected[-1] = last.forces.reshape(forces.shape[1:])
    start = _adapted.refine_statics(
        seg, corrected[0].reshape(-1, 2), problem.obstacles, q[0], _inputs(contacts[0])
    )
    # steps 1..K - 1, and K too (unused): K rows, the program that the check runs as well
    middle = _adapted_statics(problem, corrected[1:], q[1:], n_check)[:-1]
    steps = [start, *(ref for _, ref in middle), last]
    out = dict(
        forces=corrected,
        refined=steps,
        contacts=[contacts_of(r) for r in steps],
        position_error=pos,
        heading_error=head,
        verification=None,
    )
    for k, ref in enumerate(steps):
        held = adapted_status(problem, ref, tolerances)[0]
        why = "" if held in (PlanStatus.SOLVED, PlanStatus.NOT_REACHED) else held.message
        if 0 < k < K and middle[k - 1][0].status != StaticsStatus.SOLVED:
            why = f"the statics of its forces fails ({middle[k - 1][0].reason})"
        if why:
            return dict(out, status=PlanStatus.NOT_IN_EQUILIBRIUM, reason=f"step {k}: {why}")
    if rate is not None:
        change = np.abs(np.diff(corrected.reshape(K + 1, -1), axis=0)).max(axis=1)
        if np.any(change > rate * (1 + 1e-6)):
            k = int(np.argmax(change > rate * (1 + 1e-6))) + 1
            return dict(out, status=PlanStatus.RATE_LIMIT, reason=f"step {k}: above the rate")
    out["verification"] = follow_adapted(problem, corrected, steps, tolerances, n_check)
    reason = "" if status == PlanStatus.SOLVED else f"step {K}: {status.message}"
    return dict(out, status=status, reason=reason)


def _adapted_statics(problem, forces, q0, n_check: int) -> list:
    """The adapted statics of each row of ``forces`` [N] from the matching global shape of
    ``q0``: the global statics (one compiled call, :func:`follow`) finds the branch and the
    contacts, the pieces split there solve the same forces again (:func:`refine_statics`).
    Returns (global :class:`StaticsSolution`, :class:`Refined`) pairs."""
    seg = problem.segment
    if len(forces) == 0:
        return []
    sols = follow(seg, np.asarray(forces), problem.obstacles, list(q0), n_check)
    out = []
    for F, sol in zip(forces, sols, strict=True):
        contacts = [(*locate(seg, s), f, o) for s, f, o in sol.contacts]
        F = np.reshape(F, (body.n_modules(seg), 2))
        out.append((sol, _adapted.refine_statics(seg, F, problem.obstacles, sol.q, contacts)))
    return out


def follow_adapted(problem, forces, steps, tolerances: Tolerances, n_check: int = 40):
    """The adapted statics along a schedule: for every k >= 1, the adapted statics of
    ``forces[k]`` [N] from step k - 1 (``steps``: one :class:`Refined` a step) must converge,
    be stable and land on step k (module docstring, step 4). The global statics of all steps
    is one compiled call (:func:`follow`), as :func:`solve_statics_adapted` solves each."""
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    tol_m = tolerances.verify_position * L0
    starts = [r.global_q(seg) for r in steps[:-1]]
    dev, solved, stable, names = [], [], [], []
    for k, (sol, ref) in enumerate(_adapted_statics(problem, forces[1:], starts, n_check), 1):
        ok = sol.status == StaticsStatus.SOLVED and ref.residual <= tolerances.equilibrium
        dev.append(pieces_deviation(seg, ref.pieces, steps[k].pieces) if ok else np.inf)
        solved.append(ok)
        stable.append(bool(sol.stable))
        names.append("not_converged" if sol.status == StaticsStatus.SOLVED and not ok
                     else sol.status.name.lower())  # fmt: skip
    return verification_of(dev, solved, stable, names, tol_m)


def exact_rod_steps(problem, forces, q, contacts, tips) -> dict:
    """The exact elastic rod at every step k >= 1 of a schedule (``forces`` [N], global-model
    shapes ``q`` or the adapted steps' nearest ones, ``contacts`` (:class:`Contact` lists) and
    ``tips`` [m, m, rad], K + 1 rows each), each solved warm from its step's shape.

    Returns a dict: ``tip_deviation_m`` (per step k = 1..K, |rod tip - the step's tip| [m]),
    ``max_tip_deviation_m``, ``worst_step`` (the step of the largest, 1-based like the
    steps) and ``converged`` (every step's rod converged); or ``converged`` False and
    ``error`` when a step's rod fails.
    """
    devs, converged = [], True
    for k in range(1, len(forces)):
        try:
            rod = exact_rod_at(problem, forces[k], q[k], contacts[k], tips[k], tips[k])
        except (ValueError, ArithmeticError, RuntimeError) as err:
            return {"converged": False, "error": f"step {k}: {one_line(err)}"}
        devs.append(rod["tip_deviation_m"])
        converged &= rod["converged"]
    devs = np.asarray(devs)
    worst = int(np.argmax(devs))
    return {
        "tip_deviation_m": [float(v) for v in devs],
        "max_tip_deviation_m": float(devs[worst]),
        "worst_step": worst + 1,
        "converged": bool(converged),
    }


def exact_rod_or_none(problem, forces, q, contacts, tips, exact: bool | None):
    """:func:`exact_rod_steps`, or None where it does not run: ``exact=False``, obstacles
    other than circles, or SciPy missing with ``exact=None``."""
    obstacles = problem.obstacles
    if exact is False or any(obstacles.kind(k) != "circle" for k in range(obstacles.count)):
        if exact:
            raise NotImplementedError("the exact rod handles circular obstacles only")
        return None
    try:
        return exact_rod_steps(problem, forces, q, contacts, tips)
    except ImportError:
        if exact:
            raise
        return None


def prefetch(problem, n_steps: int, n_check: int = 40) -> None:
    """Start compiling, in the background, what carrying a schedule into the adapted model
    needs: the adapted kernels of a step with every contact point active and with none (the
    start and the free steps), and the global statics along the steps."""
    _adapted.prefetch(problem)
    _adapted.prefetch(problem, n_contacts=0)
    prefetch_follow(problem.segment, problem.obstacles, n_steps, n_check)

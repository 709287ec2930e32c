"""Replanning from the last answer: plans that follow a moving target and moving obstacles.

A :class:`Replanner` keeps its last solved answer of the contact-adapted model (forces, the
contacts' arc fractions and forces, the pieces' modes and the continuity multipliers: the
unknowns x of :mod:`smoothcurve.contact.adapted`) and starts the next plan from it, with the
new target, obstacles or force bound and the same contact layout. From a nearby solution the
Gauss–Newton kernel needs few iterations, so a warm replan costs a few kernel steps where a
cold plan runs a multi-start in the global model and solves every start again in the adapted
model.

One warm replan is:

1. the adapted kernel from the last x (:func:`smoothcurve.contact.adapted.resolve`: the same
   compiled program as the cold refinement, with its handling of the actuators' bounds);
2. its verification, warm too: the adapted statics of the new forces, started from the last
   answer (:func:`~smoothcurve.contact.adapted.statics_from`, the forces-fixed kernel), must
   land on the planned tip within ``Tolerances.verify_position`` L0;
3. one evaluation (:func:`~smoothcurve.contact.adapted.warm_check`): the tip, each contact's
   repulsion, the exact smallest gap along the pieces, and the sign of the statics'
   Jacobian determinant;
4. the verdict of a cold adapted answer (:func:`smoothcurve.planning.plan.adapted_status`).

The contact set is updated, not trusted: a contact whose force turns non-repulsive is dropped
(the pieces on either side merge) and the plan is solved again; an answer that penetrates an
obstacle (a contact has to appear), misses the target, leaves equilibrium or fails its
verification falls back to a cold multi-start :func:`~smoothcurve.planning.plan.plan`, and
says so (``PlanResult.warm`` is False).

Stability is carried along the branch rather than tested afresh: the cold plan's verification
(the global model's statics and its reduced Hessian) shows the first answer stable, and a warm
answer keeps that verdict only while the determinant of the adapted statics' Jacobian keeps its
sign. The matrix is singular wherever the branch folds or bifurcates, where stability can be
lost, so a change of sign sends the plan back to a cold one. After a contact is dropped the
layout changes and the warm answer gets the cold verification
(:func:`~smoothcurve.planning.verify.verify_adapted`) once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time

import numpy as np

from .._compile import cache as _cache
from .._core.jit import device_array, prng_key
from .._core.names import model_for
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..contact.shapes import Obstacles
from ..model import body
from ..solver import SolverOptions
from ..statics.solve import StaticsSolution
from ..statics.status import StaticsStatus
from .plan import _with_exact_rod, adapted_status, plan, with_refined
from .problem import PlanningProblem, PlanStatus
from .result import PlanResult
from .verify import Verification, verify_adapted


@dataclasses.dataclass(frozen=True)
class _Last:
    """The last solved answer, as a warm start.

    Attributes:
        modules: the break layout (:func:`smoothcurve.contact.adapted.layout`).
        x: the adapted unknowns of the answer.
        idx: (K,) each break's obstacle (int32).
        fmax: (M,) the force bound x's forces are scaled by [N].
        sign: the sign of the statics' Jacobian determinant at the answer (module docstring).
        result: the answer's :class:`PlanResult`.
    """

    modules: tuple
    x: np.ndarray
    idx: np.ndarray
    fmax: np.ndarray
    sign: float
    result: PlanResult


class Replanner:
    """Plans that follow a moving target and moving obstacles, each warm from the last answer
    (module docstring).

    Args:
        problem: the :class:`PlanningProblem` of the first plan: its arm, bounds, weights and
            static shape serve every later plan.
        model: as in :func:`smoothcurve.plan`; "contact-adapted" (the default) plans warm.
            "global" plans every call cold (a multi-start of the global model), and so do
            obstacles with friction (a frictional plan is a schedule from rest).
        tolerances: what counts as solved, warm and cold.
        options: the solver settings of the cold plans (:func:`smoothcurve.plan`).
        n_starts: starts of a cold plan.
        key: PRNG key or int seed of the cold plans (every cold plan uses the same one).
        verify: verify every answer (warm: the warm adapted statics; cold: as
            :func:`smoothcurve.plan` does). Without it a warm answer is SOLVED in the model.
        exact: also apply every verified answer's forces to the exact elastic rod (SciPy;
            ``verification.exact_rod``), which takes longer than the replan itself.

    ``last`` is the last :class:`PlanResult` returned, ``reason`` why the last call planned
    cold ("" after a warm answer).
    """

    def __init__(
        self,
        problem: PlanningProblem,
        *,
        model: str | None = None,
        tolerances: Tolerances = Tolerances(),  # noqa: B008
        options: SolverOptions | None = None,
        n_starts: int = 64,
        key=0,
        verify: bool = True,
        exact: bool = False,
    ):
        if not isinstance(problem, PlanningProblem):
            raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
        model = model_for(model, problem.segment.follower_force)
        self.problem = problem
        self.model = model
        self.tolerances = tolerances
        self.options = options
        self.n_starts = n_starts
        self.key = prng_key(key) if isinstance(key, int) else key
        self.verify = verify
        self.exact = exact
        self.last: PlanResult | None = None
        self.reason = ""
        self._last: _Last | None = None
        self._programs = _adapted.Programs()

    # --- the public call ---------------------------------------------------------------------

    def plan(self, target=None, obstacles=None, forces_limit=None) -> PlanResult:
        """Plan for a new ``target`` [x (m), y (m), heading (rad)], ``obstacles`` or
        ``forces_limit`` [N] (None keeps the last one), warm from the last answer.

        ``obstacles``: an :class:`Obstacles`, a list of shapes (``Obstacles.from_list``), or
        an array (k, 2) of new centres [m] for the current k obstacles (the same shapes,
        moved). ``forces_limit``: the actuators' bound, one number or one per module.

        Returns the :class:`PlanResult`, with ``warm`` True when it was planned from the last
        answer and False when it was planned cold (the first call, a change of static shape,
        or a warm solve that failed: ``reason`` says why). A cold plan after a failed warm
        solve counts the warm attempt in its ``solve_s``; when it does not solve either, the
        next call starts from the last solved answer still.
        """
        problem = self._problem(target, obstacles, forces_limit)
        t0 = time.perf_counter()
        result = None
        if not self.model.splits_at_contacts:
            reason = "the global model plans cold"
        elif problem.obstacles.frictional:  # the warm kernels are frictionless
            reason = "with friction every plan is a schedule from rest: planned cold"
        elif self._last is not None:
            try:
                result, reason = self._warm(problem)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as err:
                result, reason = None, f"the warm solve failed: {type(err).__name__}: {err}"
        elif self.last is None:
            reason = "the first plan"
        else:
            reason = "no plan solved yet: no answer to start from"
        if result is None:
            result = self._cold(problem, time.perf_counter() - t0)
        self.problem, self.last, self.reason = problem, result, reason if not result.warm else ""
        return result

    # --- inputs ------------------------------------------------------------------------------

    def _problem(self, target, obstacles, forces_limit) -> PlanningProblem:
        """The last problem with the new values (checked by PlanningProblem)."""
        changes = {}
        if target is not None:
            changes["target"] = np.asarray(target, dtype=np.float64)
        if obstacles is not None:
            changes["obstacles"] = self._obstacles(obstacles)
        if forces_limit is not None:
            changes["force_max"] = forces_limit
        return dataclasses.replace(self.problem, **changes) if changes else self.problem

    def _obstacles(self, obstacles) -> Obstacles:
        if isinstance(obstacles, Obstacles):
            return obstacles
        try:
            centers = np.asarray(obstacles, dtype=np.float64)
        except (TypeError, ValueError):  # shapes, pairs or dicts
            return Obstacles.from_list(obstacles)
        current = self.problem.obstacles
        if centers.ndim != 2 or centers.shape[1] != 2:
            return Obstacles.from_list(obstacles)
        if centers.shape[0] != current.count:
            raise ValueError(
                f"obstacles: {centers.shape[0]} centres for {current.count} obstacles (give "
                "one [x, y] per obstacle, or a list of shapes)"
            )
        if not np.all(np.isfinite(centers)):
            raise ValueError("obstacles: the centres must be finite [m]")
        return dataclasses.replace(current, centers=device_array(centers))

    # --- cold --------------------------------------------------------------------------------

    def _cold(self, problem, spent_s: float) -> PlanResult:
        """A multi-start :func:`plan`; ``spent_s`` [s] (a failed warm attempt) joins its
        solve_s. A solved contact-adapted answer becomes the next warm start."""
        result = plan(
            problem, self.key, self.n_starts, tolerances=self.tolerances, options=self.options,
            verify=self.verify, exact=self.exact, model=self.model,
        )  # fmt: skip
        result = dataclasses.replace(result, warm=False, solve_s=result.solve_s + spent_s)
        usable = result.status == PlanStatus.SOLVED and (
            result.model.splits_at_contacts or not result.contacts
        )
        if self.model.splits_at_contacts and usable:  # else the last solved answer stays
            clock = _Clock()
            with clock("verify"):  # the warm start's own statics: part of the answer's check
                last = self._remember(problem, result)
            result = dataclasses.replace(
                result,
                compile_s=result.compile_s + clock.compile_s,
                verify_s=result.verify_s + clock.run_s["verify"],
            )
            if last is not None:
                self._last = dataclasses.replace(last, result=result)
        return result

    def _remember(self, problem, result: PlanResult) -> _Last | None:
        """The warm start of a solved cold answer: its x, the multipliers solved by the warm
        statics of its own forces, and the sign of its statics' determinant."""
        b = problem.segment
        M = body.n_modules(b)
        modules, x, idx, fmax, fcmax = warm_vector(problem, result)
        obstacles = problem.obstacles
        xs, res = _adapted.statics_from(
            b, modules, x, x[: 2 * M], obstacles, idx, fmax, fcmax, run=self._programs
        )
        _, check = self._judged(problem, modules, x, xs, idx, fmax, fcmax, res, True)
        if not (res <= self.tolerances.equilibrium and np.isfinite(check["logdet"])):
            return None
        return _Last(modules, xs, idx, fmax, float(check["sign"]), result)

    # --- warm --------------------------------------------------------------------------------

    def _warm(self, problem):
        """(the warm answer, "") or (None, why it is not one)."""
        last = self._last
        if problem.obstacles.count != last.result.problem.obstacles.count:
            return None, "the number of obstacles changed"
        b, obstacles = problem.segment, problem.obstacles
        M = body.n_modules(b)
        fmax, fcmax = _bounds(problem)
        target = np.asarray(problem.target)
        weights = np.asarray(problem.weights.Q, np.float64)
        modules, x0, idx = last.modules, np.array(last.x), last.idx
        x0[: 2 * M] *= np.repeat(last.fmax / fmax, 2)  # the same forces, in the new bound
        clock = _Clock()
        layout_changed = False
        while True:
            with clock("solve"):
                x, res, in_bounds = _adapted.resolve(
                    b, modules, x0, obstacles, idx, target, weights, fmax, fcmax,
                    run=self._programs,
                )  # fmt: skip
            with clock("verify"):  # the new forces' statics, from the last answer
                args = (b, modules, x0, x[: 2 * M], obstacles, idx, fmax, fcmax)
                xs, res_s = (
                    _adapted.statics_from(*args, run=self._programs) if self.verify else (x, res)
                )
                ref, check = self._judged(problem, modules, x, xs, idx, fmax, fcmax, res, in_bounds)
            status, pos, head = adapted_status(problem, ref, self.tolerances)
            pulling = check["repulsion"] < 0.0
            if status != PlanStatus.CONTACT_INVALID or not pulling.any():
                break
            # a contact that pulls has left: merge its pieces and solve again without it
            modules, x0 = _adapted.drop_breaks(b, modules, x0, ~pulling)
            idx, layout_changed = idx[~pulling], True
        if status != PlanStatus.SOLVED:
            return None, f"the warm solve failed: {status.message}"
        result = self._answer(problem, last.result, ref, status, pos, head)
        if self.verify:
            with clock("verify"):
                if layout_changed:  # no determinant to compare with: the cold verification
                    v = verify_adapted(result, tolerances=self.tolerances)
                else:
                    v = self._verification(problem, result, ref, xs, res_s, check, last.sign)
            if not v.holds:
                return None, f"the warm verification failed: {v.reason}"
            result = dataclasses.replace(result, verification=v)
        result = dataclasses.replace(
            result, compile_s=clock.compile_s, solve_s=clock.run_s["solve"],
            refine_s=clock.run_s["solve"], verify_s=clock.run_s["verify"],
        )  # fmt: skip
        if self.exact and result.verification is not None:
            result = _with_exact_rod(result, True)
        self._last = _Last(modules, x, idx, fmax, float(check["sign"]), result)
        return result, ""

    def _judged(self, problem, modules, x, xs, idx, fmax, fcmax, res, in_bounds):
        return _adapted.judged(
            problem.segment, modules, x, xs, problem.obstacles, idx, fmax, fcmax, res,
            in_bounds, n_dense=self.tolerances.dense_points, run=self._programs,
        )  # fmt: skip

    def _answer(self, problem, base: PlanResult, ref, status, pos, head) -> PlanResult:
        """The warm answer as a :class:`PlanResult` (numpy only: no program runs)."""
        return with_refined(
            base,
            ref,
            status,
            pos,
            head,
            problem=problem,
            best=0,
            n_starts=0,
            n_solved=0,
            starts={k: np.asarray(v)[:0] for k, v in base.starts.items()},
            adapted_starts=None,
            model_note="",
            warm=True,
        )

    def _verification(self, problem, result, ref, xs, res_s, check, sign) -> Verification:
        """The warm statics' verdict (module docstring), as a :class:`Verification`."""
        tol = self.tolerances
        b = problem.segment
        L0 = float(body.length_scale(b))
        d = check["statics_tip"] - ref.tip_pose
        distance = float(np.hypot(d[0], d[1]))
        M, K = body.n_modules(b), len(ref.contact_module)
        alpha_s = xs[2 * M + 2 * K : xs.shape[0] - K]
        q_difference = float(np.max(np.abs(alpha_s - ref.pieces.alpha.ravel()), initial=0.0))
        if not res_s <= tol.equilibrium:
            reason = f"the warm adapted statics did not converge (residual {res_s:.2g})"
        elif distance > tol.verify_position * L0:
            reason = (
                f"the warm adapted statics of the planned forces settles {distance:.3g} m "
                f"({distance / L0:.3g} L0) from the planned tip, beyond {tol.verify_position:g} L0"
            )
        elif not np.isfinite(float(check["logdet"])):
            reason = (
                "the adapted statics' Jacobian is singular: the branch folds or bifurcates here"
            )
        elif float(check["sign"]) != sign:
            reason = (
                "the adapted statics' Jacobian changed sign since the last verified answer: "
                "the branch passed a fold or a bifurcation, where stability may be lost"
            )
        else:
            reason = ""
        n_obs = problem.obstacles.count
        sigma, force, active = np.zeros(n_obs), np.zeros(n_obs), np.zeros(n_obs, bool)
        for j, c, f, o in zip(
            ref.contact_module, ref.contact_sigma, ref.contact_force, ref.contact_obstacle,
            strict=True,
        ):  # fmt: skip
            sigma[o], force[o], active[o] = j + c, f, True
        solved = StaticsStatus.SOLVED if res_s <= tol.equilibrium else StaticsStatus.NOT_CONVERGED
        statics = StaticsSolution(
            q=result.q,
            tip_pose=check["statics_tip"],
            contact_sigma=sigma,
            contact_force=force,
            contact_active=active,
            status_code=np.asarray(int(solved)),
            min_gap=np.asarray(ref.min_gap),
            min_eigenvalue=np.asarray(np.nan),  # not computed warm: the sign carries stability
            equilibrium_residual=np.asarray(res_s * float(body.moment_scale(b))),
            length_residual=np.asarray(0.0),
            contacts_are_minima=np.asarray(True),
            near_active_set_change=np.asarray(False),
            stage1_code=np.asarray(0),
        )
        return Verification(
            statics=statics,
            position_difference=distance,
            heading_difference=float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2])))),
            q_difference=q_difference,
            stable=reason == "",
            holds=reason == "",
            reason=reason,
        )


class _Clock:
    """Seconds spent in named parts of a call, the programs built meanwhile (compile and
    trace, :data:`smoothcurve._compile.cache.seconds`) counted apart as ``compile_s``."""

    def __init__(self):
        self.run_s = {"solve": 0.0, "verify": 0.0}
        self.compile_s = 0.0

    @contextlib.contextmanager
    def __call__(self, part: str):
        t0, built0 = time.perf_counter(), _built_s()
        try:
            yield
        finally:
            elapsed, built = time.perf_counter() - t0, _built_s() - built0
            built = min(built, elapsed)  # the background threads' builds count only while waited
            self.compile_s += built
            self.run_s[part] += elapsed - built


def _built_s() -> float:
    return _cache.seconds["trace"] + _cache.seconds["xla"]


def warm_vector(problem, result: PlanResult):
    """A solved answer as the contact-adapted kernel's unknowns: (modules (the break layout),
    x, obstacle indices, fmax (M,) [N], fcmax [N]), its contacts as the breaks and its
    multipliers mu zero (the warm statics of its own forces solves them). A contact-free
    answer of the global model gives its arcs as pieces."""
    b = problem.segment
    M = body.n_modules(b)
    fmax, fcmax = _bounds(problem)
    contacts = sorted(result.contacts, key=lambda k: (k.module, k.sigma))
    modules = _adapted.layout([k.module for k in contacts])
    c = np.asarray([k.sigma for k in contacts], np.float64)
    f = np.asarray([k.force for k in contacts], np.float64)
    idx = np.asarray([k.obstacle for k in contacts], np.int32)
    forces = np.reshape(np.asarray(result.forces, np.float64), (M, 2))
    if result.pieces is not None:
        x = _adapted.vector(forces, c, f, result.pieces.alpha, np.zeros(len(c)), fmax, fcmax)
    else:  # a contact-free answer of the global model: its arcs, as pieces
        x = _adapted.global_start(b, modules, result.q, forces, c, f, fmax, fcmax)
    return modules, x, idx, fmax, fcmax


def _bounds(problem):
    """(force bound (M,) [N], contact-force bound [N]) as numpy float64."""
    M = body.n_modules(problem.segment)
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,)).copy()
    return fmax, np.asarray(problem.contact_force_max, dtype=np.float64)

"""The outcome of a plan: the best start, its contacts, the verification, the summary and
the JSON, and how the best start is chosen among the solved ones."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .._core.names import Model
from .._core.tolerances import Tolerances
from ..model import body
from ..model.shape import Shape, shape_of
from ..statics.describe import body_json, locate, shape_json, shape_lines
from .problem import PlanningProblem, PlanStatus
from .verify import verify_many


@dataclasses.dataclass(frozen=True)
class Contact:
    """A contact of a plan: arc fraction sigma of module ``module`` (0-based), signed normal
    force [N] along [sin phi, -cos phi], obstacle index. ``s = module + sigma`` is its arm
    coordinate (for a segment, s = sigma)."""

    sigma: float
    force: float
    obstacle: int
    module: int = 0
    friction_force: float = 0.0  # f_t [N] along the backbone's tangent, + towards the tip
    state: str = ""  # with friction: "stick" or "slip" (docs/friction.md)
    friction_used: float = 0.0  # |f_t| / (mu f_n)

    @property
    def s(self) -> float:
        return self.module + self.sigma


def contacts_of(ref) -> list:
    """The active contacts of a contact-adapted equilibrium
    (:class:`smoothcurve.contact.adapted.Refined`), as :class:`Contact` objects."""
    return [
        Contact(float(c), float(f), int(o), int(j))
        for j, c, f, o in zip(
            ref.contact_module, ref.contact_sigma, ref.contact_force, ref.contact_obstacle,
            strict=True,
        )
    ]  # fmt: skip


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """The outcome of :func:`plan`.

    ``status`` is the plan's. SOLVED when a start is solved and, when verification ran (the
    default), the forward statics holds it: ``best`` is then the cheapest solved start whose
    verification holds. VERIFICATION_FAILED when starts are solved in the model but none of the
    cheapest ones checked holds (``best`` is the cheapest, with its failed ``verification``).
    Otherwise NOT_REACHED with ``best`` the closest feasible start when one exists, else the
    status of the start with the smallest error. With contact off every start that converges
    clears the obstacles (a witness constraint at each obstacle's gap minimum), and one that
    does not is replaced by the arcs of its forces when they clear (:func:`_planning._answer`),
    so PENETRATION is left only when no start's shape clears. ``starts`` holds every start's
    arrays (status, cost, errors, forces, q, ...), one row a start. ``verification`` is None
    when it did not
    run (``verify=False``, or no start solved); ``verify_s`` is its time [s], compile included.
    In the contact-adapted model ``starts`` holds the adapted model's verdicts (the global
    ones as ``starts["global_status"]``) and ``adapted_starts`` every start's adapted answer
    (:func:`smoothcurve.contact.adapted.refine_starts`).
    """

    problem: PlanningProblem
    status: PlanStatus
    best: int
    forces: np.ndarray
    q: np.ndarray
    contacts: list
    tip_pose: np.ndarray
    position_error: float
    heading_error: float
    n_starts: int
    n_solved: int
    starts: dict
    compile_s: float
    solve_s: float
    contact_enabled: bool
    verification: object = None
    verify_s: float = 0.0
    model: Model = Model.GLOBAL
    pieces: object = None
    model_note: str = ""
    refine_s: float = 0.0
    adapted_starts: dict | None = None
    warm: bool | None = None  # a Replanner's answer: True warm from its last, False cold
    friction: dict | None = None  # with friction: the schedule from rest (planning/friction.py)

    def __post_init__(self):  # the model by its member, also where a caller gave its name
        object.__setattr__(self, "model", Model(self.model))

    @property
    def message(self) -> str:
        return self.status.message

    @property
    def shape(self) -> Shape:
        """The answer's shape in the answering model (:mod:`smoothcurve.model.shape`)."""
        return shape_of(self.problem.segment, self.q, self.pieces)

    def summary(self) -> str:
        seg = self.problem.segment
        lines = [
            f"status: {self.status.name.lower()} ({self.message})",
            f"starts: {self.n_solved} of {self.n_starts} solved"
            + (f" in the {self.model} model" if self.pieces is not None else "")
            + (self._friction_starts() if self.friction else "")
            + ("" if self.contact_enabled else " (contact disabled)"),
            *shape_lines(self.shape, self.forces),
        ]
        lines += [
            f"tip pose: [{self.tip_pose[0]:.6f} m, {self.tip_pose[1]:.6f} m, "
            f"{self.tip_pose[2]:.6f} rad]",
            f"tip error: position {self.position_error:.3e} m, "
            f"heading {self.heading_error:.3e} rad",
        ]
        if self.model is not Model.GLOBAL:
            lines.append(f"model: {self.model} ({len(self.pieces.module)} pieces)")
        elif self.model_note:
            lines.append(f"model: global ({self.model_note})")
        for k in self.contacts:
            where = f"module {k.module + 1}, " if body.is_arm(seg) else ""
            rubs = (
                f", friction force = {k.friction_force:.4f} N ({k.state}, "
                f"{100 * k.friction_used:.0f}% of the cone)"
                if self.friction
                else ""
            )
            lines.append(
                f"contact: {where}sigma = {k.sigma:.4f}, force = {k.force:.4f} N{rubs}, "
                f"obstacle {k.obstacle}"
            )
        if self.friction:
            legs = " -> ".join(
                "[" + ", ".join(f"{v:.4f}" for v in np.ravel(w)) + "] N"
                for w in self.friction["schedule"]
            )
            lines.append(f"schedule from rest: {legs}")
        v = self.verification
        if v is not None:
            lines.append(
                f"verified by {'the schedule' if self.friction else 'forward statics'}: "
                f"{'holds' if v.holds else 'does not hold'} "
                f"(tip difference {v.position_difference:.1e} m"
                + (", stable)" if v.holds else f"): {v.reason}")
            )
            rod = v.exact_rod
            if rod is not None and "error" in rod:
                lines.append(f"exact elastic rod: not solved ({rod['error']})")
            elif rod is not None:
                L0 = float(body.length_scale(seg))
                lines.append(
                    f"on an exact elastic rod the tip lands {1e3 * rod['tip_deviation_m']:.2f} mm "
                    f"from the target ({rod['tip_deviation_m'] / L0:.1e} L0), "
                    f"{rod['heading_deviation_rad']:.1e} rad off"
                    + ("" if rod["converged"] else " (the exact rod did not converge)")
                )
                missed = rod["tip_deviation_m"] > Tolerances().position * L0
                if self.model is Model.GLOBAL and missed:
                    lines.append(
                        "  (the contact-adapted model plans for the exact rod: --model "
                        'contact-adapted, or model="contact-adapted")'
                    )
        else:
            lines.append(f"verification: {self.verification_note}")
        lines.append(
            f"timing: compile {self.compile_s:.2f} s, solve {self.solve_s:.2f} s"
            + (f" (of which contact-adapted {self.refine_s:.2f} s)" if self.refine_s else "")
            + f", verify {self.verify_s:.2f} s"
        )
        return "\n".join(lines)

    def _friction_starts(self) -> str:
        status = np.asarray(self.starts["status"])
        tried = int(np.sum(status != PlanStatus.NOT_RUN))
        free = int(np.sum(np.asarray(self.starts["frictionless_status"]) == PlanStatus.SOLVED))
        return (f" with friction ({tried} tried, the closest first; {free} solved without "
                "friction)")  # fmt: skip

    @property
    def verification_note(self) -> str:
        """Why there is no verification ("" when there is one)."""
        if self.verification is not None:
            return ""
        if self.model is not Model.GLOBAL and self.status != PlanStatus.SOLVED:
            return "not run: the contact-adapted plan is not solved"
        if self.n_solved == 0:
            return "not run: no start is solved"
        return "not run (verify=False): the plan holds in the model, untested by the statics"

    def to_dict(self) -> dict:
        seg = self.problem.segment
        contacts = [(k.s, k.force, k.obstacle) for k in self.contacts]
        out = {
            "status": self.status.name.lower(),
            "message": self.message,
            **body_json(seg),
            **shape_json(self.shape, self.forces, contacts),
            "tip_pose": [float(v) for v in self.tip_pose],
            "target": [float(v) for v in self.problem.target],
            "obstacles": self.problem.obstacles.to_json(),
            "tip_error": {"position": self.position_error, "heading": self.heading_error},
            "starts": {
                "total": self.n_starts,
                "solved": self.n_solved,
                "status": [PlanStatus(int(s)).name.lower() for s in self.starts["status"]],
            },
            "timing": {
                "compile_s": self.compile_s,
                "solve_s": self.solve_s,
                "verify_s": self.verify_s,
                **({"refine_s": self.refine_s} if self.model is not Model.GLOBAL else {}),
            },
            "warm": self.warm,
            **({"model_note": self.model_note} if self.model_note else {}),
            "contact_enabled": self.contact_enabled,
            "verification": {"holds": None, "reason": self.verification_note}
            if self.verification is None
            else self.verification.to_dict(),
            **({"friction": self.friction} if self.friction else {}),
        }
        if self.friction:
            for c, k in zip(out["contacts"], self.contacts, strict=True):
                c.update(friction_force=k.friction_force, state=k.state,
                         friction_used=k.friction_used)  # fmt: skip
        return out


VERIFY_TRIES = 16  # solved starts checked per problem, cheapest first (a warm check is cheap)


def _verified(results: list, tol: Tolerances, tries: int = VERIFY_TRIES) -> list:
    """Best plan = the cheapest solved start whose forces, applied alone, hold a stable shape.

    Checks up to ``tries`` solved starts of each problem, cheapest first, with the forward
    statics: round r checks the r-th candidate of every problem that has none holding yet, all
    in one compiled call (padded to one size, so that the rounds share a compile). A problem
    whose candidates all fail becomes VERIFICATION_FAILED, with its cheapest start and that
    start's verification, so the user sees why.
    """
    t0 = time.perf_counter()
    out = list(results)
    order = [_solved_by_cost(r.starts)[:tries] for r in results]
    pending = [i for i, r in enumerate(results) if r.status == PlanStatus.SOLVED]
    size, first = len(pending), {}
    for k in range(tries):
        todo = [i for i in pending if k < len(order[i])]
        if not todo:
            break
        cands = [_summarise_as(results[i], int(order[i][k])) for i in todo]
        checks = verify_many(cands + [cands[-1]] * (size - len(cands)), tolerances=tol)
        for i, cand, v in zip(todo, cands, checks, strict=False):
            cand = dataclasses.replace(cand, verification=v)
            first.setdefault(i, cand)
            if v.holds:
                out[i] = cand
                pending.remove(i)
    for i in pending:
        out[i] = dataclasses.replace(first[i], status=PlanStatus.VERIFICATION_FAILED)
    seconds = time.perf_counter() - t0
    return [dataclasses.replace(r, verify_s=seconds) for r in out]


def _summarise_as(result: PlanResult, best: int) -> PlanResult:
    """The same plan, with start ``best`` as its answer."""
    return _summarise(
        result.problem,
        result.starts,
        result.compile_s,
        result.solve_s,
        result.contact_enabled,
        result.n_starts,
        best=best,
    )


def _solved_by_cost(starts) -> np.ndarray:
    solved = np.flatnonzero(starts["status"] == PlanStatus.SOLVED)
    return solved[np.argsort(starts["cost"][solved], kind="stable")]


def _summarise(problem, starts, compile_s, solve_s, contact, n_starts, best=None) -> PlanResult:
    status = starts["status"]
    solved = _solved_by_cost(starts)
    if solved.size:
        best = int(solved[0]) if best is None else best
        plan_status = PlanStatus.SOLVED
    else:
        feasible = np.flatnonzero(status == PlanStatus.NOT_REACHED)
        pool = feasible if feasible.size else np.arange(n_starts)
        err = (
            starts["position_error"][pool] / float(body.length_scale(problem.segment))
            + starts["heading_error"][pool]
        )
        err = np.where(np.isfinite(err), err, np.inf)
        best = int(pool[np.argmin(err)])
        plan_status = PlanStatus(int(status[best]))
    contacts = [
        Contact(locate(problem.segment, s)[1], float(f), int(o), locate(problem.segment, s)[0])
        for s, f, o, a in zip(
            starts["contact_sigma"][best],
            starts["contact_force"][best],
            starts["contact_obstacle"][best],
            starts["contact_active"][best],
            strict=True,
        )
        if a  # an inactive contact's force is below Tolerances.contact_force: reported as 0
    ]
    return PlanResult(
        problem=problem,
        status=plan_status,
        best=best,
        forces=starts["forces"][best],
        q=starts["q"][best],
        contacts=contacts,
        tip_pose=starts["tip"][best],
        position_error=float(starts["position_error"][best]),
        heading_error=float(starts["heading_error"][best]),
        n_starts=n_starts,
        n_solved=int(solved.size),
        starts=starts,
        compile_s=compile_s,
        solve_s=solve_s,
        contact_enabled=contact,
    )

"""IPOPT (CasADi) on the contact-adapted model's own equations: the replanner's warm kernel's
problem, handed to an interior-point solver instead of the Gauss–Newton SQP.

The unknowns are the kernel's, x = [u (2 M), c (K), f (K), alpha (P n), mu (K)]
(:mod:`smoothcurve.contact.adapted.kernel`), with the contact layout (the breaks' modules and
obstacles) fixed. The NLP is

    min_x  0.5 |e(x)|^2 + 0.5 PROXIMAL |x[:2M+2K] - x_prev[:2M+2K]|^2
    s.t.   h(x) = 0,   0 <= u <= 1

with e = :func:`smoothcurve.contact.adapted.objective` (the weighted tip-pose error, 3 entries),
h = :func:`smoothcurve.contact.adapted.equalities` (equilibrium, curvature continuity, gap and
tangency at each contact), and the proximal term the kernel's own (``PROXIMAL`` on forces and
contacts, towards the warm start). The kernel holds the forces in [0, 1] by rounds of clamping
(``bound_rounds``); IPOPT takes them as bounds.

JAX into IPOPT: the objective, its gradient, h and its (dense) Jacobian are jitted and
compiled ahead of time (``jax.jit(...).lower(...).compile()``) for the layout's shapes, as two
programs, (f, h) and (grad f, dh/dx), each run once per new point (IPOPT asks for f and h at
every trial point, CasADi for f again with grad f and for h with dh/dx at an accepted one). Two
``casadi.Callback`` objects wrap the objective and h (``eval_buffer``: the arguments and results
are memoryviews, no DM conversion), each with ``has_jacobian`` and a second Callback as its
Jacobian (the gradient row, the constraint Jacobian), so that CasADi's ``nlpsol`` builds IPOPT's
gradient and Jacobian from them. The target and x_prev change between solves: they are held in
a small mutable state read by the callbacks, so that the NLP is built once. The Hessian is
IPOPT's limited-memory (L-BFGS) approximation.
"""

from __future__ import annotations

import time

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np

from smoothcurve.contact import adapted
from smoothcurve.model import body
from smoothcurve.model.pieces import structure
from smoothcurve.planning.replan import warm_vector

MAX_ITER = 1000
# IPOPT's stopping rules, two settings: tol is its scaled NLP error (dual infeasibility,
# constraint violation, complementarity), constr_viol_tol its max |h| (unscaled); an
# "acceptable" exit (15 iterations within acceptable_tol = 1e-6) allows max |h| up to
# acceptable_constr_viol_tol (IPOPT's default 1e-2).
SETTINGS = {
    "tol 1e-10": {"ipopt.tol": 1e-10, "ipopt.constr_viol_tol": 1e-10},
    "tol 1e-8, constraints 1e-10": {
        "ipopt.tol": 1e-8,
        "ipopt.constr_viol_tol": 1e-10,
        "ipopt.acceptable_constr_viol_tol": 1e-10,
    },
}


class _State:
    """What changes between solves (the target and the proximal centre) and the last point's
    values: ``at(x, 0)`` is (f, h) at x, ``at(x, 1)`` is (grad f, dh/dx), each one compiled
    program run per new x (CasADi asks for f again with grad f, and for h with dh/dx)."""

    def __init__(self, nx, values, derivatives):
        self.target = np.zeros(3)
        self.x_prev = np.zeros(nx)
        self.programs = (values, derivatives)
        self.x = [None, None]
        self.out = [None, None]
        self.runs = [0, 0]
        self.seconds = 0.0

    def reset(self, target, x_prev):
        self.target, self.x_prev = target, x_prev
        self.x, self.runs, self.seconds = [None, None], [0, 0], 0.0

    def at(self, x, part):
        last = self.x[part]
        if last is None or not np.array_equal(x, last):
            t0 = time.perf_counter()
            out = self.programs[part](x, self.target, self.x_prev)
            self.out[part] = [np.asarray(v) for v in out]
            self.seconds += time.perf_counter() - t0
            self.x[part] = x.copy()
            self.runs[part] += 1
        return self.out[part]


class _Callback(ca.Callback):
    """A CasADi function of x (n,) (and, for a Jacobian, the nominal output, unused) with one
    dense output (rows, cols): ``which`` = (part, entry) of ``state.at(x, part)``;
    ``jacobian``: the Callback of its Jacobian, or None."""

    def __init__(self, name, n, shape, which, state, n_in=1, nominal=None, jacobian=None):
        ca.Callback.__init__(self)
        self.n, self.shape, self.which, self.state = n, shape, which, state
        self.n_inputs, self.nominal, self.jac = n_in, nominal, jacobian
        self.construct(name, {})

    def get_n_in(self):
        return self.n_inputs

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity.dense(*self.nominal)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(*self.shape)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        x = np.frombuffer(arg[0], dtype=np.float64)
        out = np.frombuffer(res[0], dtype=np.float64)
        part, entry = self.which
        out[:] = self.state.at(x, part)[entry].ravel(order="F")  # CasADi: column-major
        return 0

    def has_jacobian(self):
        return self.jac is not None

    def get_jacobian(self, name, inames, onames, opts):
        return self.jac


class AdaptedIpopt:
    """IPOPT on the contact-adapted model of ``problem``'s body, for the break layout
    ``modules`` (:func:`smoothcurve.contact.adapted.layout`) on obstacles ``idx`` (K,), forces
    scaled by ``fmax`` (M,) and contact forces by ``fcmax`` [N], the obstacles those of
    ``problem`` (fixed). ``settings``: a key of :data:`SETTINGS` (the stopping rules);
    ``options``: more (or other) CasADi/IPOPT options.
    ``setup_s``: the seconds spent building it (JAX compile, CasADi and IPOPT construction);
    after a solve, ``state.runs`` counts the runs of the (values, derivatives) programs and
    ``state.seconds`` their time."""

    def __init__(
        self, problem, modules, idx, fmax, fcmax, settings="tol 1e-10", max_iter=MAX_ITER,
        options=None,
    ):  # fmt: skip
        t0 = time.perf_counter()
        b, obstacles = problem.segment, problem.obstacles
        M = body.n_modules(b)
        lay = structure(M, modules)
        _, K, n, P = adapted.sizes(b, lay)
        nx = 2 * M + 3 * K + P * n
        n_prox = 2 * M + 2 * K
        weights = np.asarray(problem.weights.Q, np.float64)
        idx = np.asarray(idx, np.int32)
        fmax = np.asarray(fmax, np.float64)
        fcmax = np.asarray(fcmax, np.float64)
        self.M, self.K, self.nx = M, K, nx
        self.modules, self.lay, self.idx = tuple(modules), lay, idx
        self.fmax, self.fcmax = fmax, fcmax
        self.body, self.obstacles = b, obstacles

        def h(x):
            return adapted.equalities(x, b, lay, obstacles, idx, fmax, fcmax)

        def f(x, target, x_prev):
            e = adapted.objective(x, b, lay, target, weights, fmax, fcmax)
            d = (x - x_prev)[:n_prox]
            return 0.5 * jnp.sum(e**2) + 0.5 * adapted.PROXIMAL * jnp.sum(d**2)

        def values(x, target, x_prev):
            return f(x, target, x_prev), h(x)

        def derivatives(x, target, x_prev):
            return jax.grad(f)(x, target, x_prev), jax.jacfwd(h)(x)

        x_s = jax.ShapeDtypeStruct((nx,), jnp.float64)
        t_s = jax.ShapeDtypeStruct((3,), jnp.float64)
        aot = [jax.jit(fn).lower(x_s, t_s, x_s).compile() for fn in (values, derivatives)]
        self.h = jax.jit(h).lower(x_s).compile()
        self.state = st = _State(nx, *aot)
        m = st.at(np.zeros(nx), 0)[1].shape[0]
        self.m = m
        self.jax_s = time.perf_counter() - t0

        t1 = time.perf_counter()
        self._f_jac = _Callback("f_jac", nx, (1, nx), (1, 0), st, 2, (1, 1))
        self._h_jac = _Callback("h_jac", nx, (m, nx), (1, 1), st, 2, (m, 1))
        self._f = _Callback("f", nx, (1, 1), (0, 0), st, jacobian=self._f_jac)
        self._h = _Callback("h", nx, (m, 1), (0, 1), st, jacobian=self._h_jac)
        x = ca.MX.sym("x", nx)
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.hessian_approximation": "limited-memory",
            **SETTINGS[settings],
            "ipopt.max_iter": max_iter,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
            "ipopt.mu_init": 1e-6,
            **(options or {}),
        }
        nlp = {"x": x, "f": self._f(x), "g": self._h(x)}
        self.solver = ca.nlpsol("adapted", "ipopt", nlp, opts)
        lo, hi = np.full(nx, -np.inf), np.full(nx, np.inf)
        lo[: 2 * M], hi[: 2 * M] = 0.0, 1.0
        self.lbx, self.ubx = lo, hi
        self.lbg = self.ubg = np.zeros(m)
        self.lam_x, self.lam_g = np.zeros(nx), np.zeros(m)
        self.casadi_s = time.perf_counter() - t1
        self.setup_s = time.perf_counter() - t0

    def solve(self, x0, target):
        """IPOPT from ``x0`` (also the proximal centre) to ``target`` [m, m, rad], its
        multipliers warm from the last solve. Returns (x, seconds of the ``nlpsol`` call,
        IPOPT's stats)."""
        st = self.state
        x0 = np.asarray(x0, np.float64)
        st.reset(np.asarray(target, np.float64), x0.copy())
        x_start = x0.copy()
        x_start[: 2 * self.M] = np.clip(x_start[: 2 * self.M], 0.0, 1.0)
        t0 = time.perf_counter()
        sol = self.solver(
            x0=x_start, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg,
            lam_x0=self.lam_x, lam_g0=self.lam_g,
        )  # fmt: skip
        seconds = time.perf_counter() - t0
        x = np.asarray(sol["x"]).ravel()
        self.lam_x = np.asarray(sol["lam_x"]).ravel()
        self.lam_g = np.asarray(sol["lam_g"]).ravel()
        return x, seconds, self.solver.stats()

    def residual(self, x) -> float:
        """max |h(x)| (the kernel's residual)."""
        return float(np.max(np.abs(np.asarray(self.h(np.asarray(x, np.float64)))), initial=0.0))


def warm_start_of(problem, result):
    """(modules, x, idx, fmax, fcmax) of a solved contact-adapted plan, as the replanner
    keeps it (:meth:`smoothcurve.Replanner._remember`): the plan's x, its multipliers mu from
    the warm statics of its own forces."""
    M = body.n_modules(problem.segment)
    modules, x, idx, fmax, fcmax = warm_vector(problem, result)
    b = problem.segment
    xs, _ = adapted.statics_from(b, modules, x, x[: 2 * M], problem.obstacles, idx, fmax, fcmax)
    return modules, xs, idx, fmax, fcmax


def judge(problem, solver: AdaptedIpopt, x, x_prev, tolerances):
    """An IPOPT answer judged as the replanner judges a warm answer: the adapted model's
    verdict (:func:`smoothcurve.planning.plan.adapted_status`: residual, bounds, penetration,
    repulsion, tip) and the warm verification's tip test (the adapted statics of the answer's
    forces, from ``x_prev``, lands within ``verify_position`` L0 of the planned tip). Returns
    {"status", "verified", "residual", "tip_ok", "position", "heading"}."""
    from smoothcurve.planning.plan import adapted_status

    b, M = solver.body, solver.M
    L0 = float(body.length_scale(b))
    res = solver.residual(x)
    u = x[: 2 * M]
    in_bounds = bool(np.all((u >= 0.0) & (u <= 1.0)))
    modules = solver.modules
    args = (problem.obstacles, solver.idx, solver.fmax, solver.fcmax)
    xs, res_s = adapted.statics_from(b, modules, x_prev, u, *args)
    ref, check = adapted.judged(
        b, modules, x, xs, *args, res, in_bounds, n_dense=tolerances.dense_points
    )
    status, pos, head = adapted_status(problem, ref, tolerances)
    d = check["statics_tip"] - ref.tip_pose
    verified = bool(
        res_s <= tolerances.equilibrium and np.hypot(d[0], d[1]) <= tolerances.verify_position * L0
    )
    tip_ok = pos <= tolerances.position * L0 and head <= tolerances.heading
    return dict(
        status=status, verified=verified, residual=res, tip_ok=bool(tip_ok), position=pos,
        heading=head,
    )  # fmt: skip

"""Independent reference solutions for checking the model (model.md §7, §8, §11). Needs SciPy.

These do not use the Smooth Curvature Model: the elastica is integrated by shooting with
SciPy's DOP853, so comparing against it tests the model, not the code against itself.

The exact rod
-------------
:func:`exact_rod` is the equilibrium of an inextensible planar Kirchhoff rod (model.md §11),
written in plain NumPy/SciPy and sharing no code with the model:

* clamped at the origin, heading +x; arc length s in [0, L], L = sum of the module lengths;
* modules base to tip, module j of length L_j with a constant bending stiffness EI_j;
* module j's actuator couple M_a,j acts between its base and its tip plate (model.md §8:
  actuators are internal to their module), so it adds a constant bending moment M_a,j over
  module j's span only, and the moment at the tip is the last module's couple;
* dead point loads [Fx, Fy] at given arc positions;
* contact with circles and half-planes (walls: gap n . (p - p0)), with complementarity: at a
  contact the gap is 0, the rod is tangent to the obstacle (or, at the free end, merely
  touches it), and the normal force f_n >= 0 acts along the obstacle's outward normal;
  elsewhere there is no force and the gap is >= 0;
* optionally Coulomb friction (below).

With the bending moment m(s) = M_a(s) + m_F(s), where M_a(s) is the couple of the module
that holds s, the state obeys

    theta' = m / EI,   (x, y)' = (cos theta, sin theta),   m_F' = -(t x N(s)),

where N(s) is the sum of the external forces distal to s (piecewise constant: it jumps at
the loads and contacts) and t = (cos theta, sin theta). The end condition is m_F(L) = 0,
i.e. m(L) equals the last module's couple. So m_F(s) = sum over the distal forces of
(p_i - p(s)) x F_i: a positive couple bends the rod counter-clockwise, like alpha_1 > 0.

**Shooting.** The unknowns are the base moment and, for each contact, its arc position s_c,
the polar angle psi of the contact point on the circle and the force magnitude f (the force
is f (cos psi, sin psi)). The conditions are m_F(L) = 0, p(s_c) = centre + r (cos psi,
sin psi) (gap = 0 and the force along the outward normal) and t(s_c) . (cos psi, sin psi) = 0
(tangency); a contact at the free end drops s_c and tangency. They are solved in units of L,
EI/L and EI/L^2, to a residual below 1e-11 (typically 1e-15): first by a quasi-Newton method
of our own (a differenced Jacobian, Broyden's updates, only steps that decrease the residual),
which converges from a warm start or a continuation step; where it does not, by
``scipy.optimize.root`` (MINPACK hybrd) from the same start, falling back to
Levenberg-Marquardt. A warm check of a plan thus never imports ``scipy.optimize``.

Between the point forces (and inside one module) N, EI and M_a are constant, so the rod is
an elastica there. Each such piece is integrated with an adaptive Taylor series of order 28
(its coefficients from the exact recurrences for sin and cos of a series), which gives the
state to ~1e-15 in a few steps and serves the dense output; ``method="dop853"`` integrates
the same pieces with SciPy's DOP853 (rtol 1e-12) instead, as a cross-check.

**Contacts** are found with a primal active set: the contact-free rod first (loads ramped in
from zero by continuation, so the natural branch is followed), then repeatedly: move a
contact that slid past the free end onto the end, drop the contact whose force pulls most
(f < 0), else add a contact (f = 0) at the deepest penetration of the rod into an obstacle,
and re-solve, until no penetration and no pulling force is left. Should a new contact not
converge, the penetrated obstacles are grown from radii at which the rod just clears them
to their full radii, solving as they grow; as a last resort loads, couples and contacts are
ramped together from zero. Non-penetration is checked at the end on a dense sampling (at
least 2001 points) with each local gap minimum refined by resampling to 1e-13 L:
``RodSolution.min_gap`` reports it, and ``converged`` requires it >= -1e-9 L.

**Friction.** With a coefficient mu > 0 the force at a contact is F = f_n n_out + f_t t_obs,
t_obs the obstacle's unit tangent with t_obs . t_rod > 0 (t_rod = t_obs at an interior
contact), |f_t| <= mu f_n, f_t > 0 pushing the rod towards its tip. The law is incremental,
over a load step from the previous equilibrium: the slip is delta = Delta u - L_bar Delta
sigma [m] (u the contact point's distance along the obstacle's surface, positive along t_obs;
sigma = s / L; L_bar the mean of the step's two total lengths; a tip contact has delta =
Delta u). A sticking contact has delta = 0 (the unknown f_t joins the shooting with this
condition), a slipping one f_t = -mu f_n sign(delta). Per step an active set finds the
pattern: each contact starts in its previous state (a new one sticking); a sticking contact
with |f_t| > mu f_n slips, against its trial f_t; a slipping one whose delta runs with f_t (or
is 0) sticks; until consistent. A contact that pulls separates. A contact new in a step
touches down inside it: the load at which the rod first reaches the obstacle is bracketed on
the step's linear interpolation (lengths, stiffnesses, couples and loads) by Brent's method to
1e-12 of the step, the touchdown point becomes its anchor, and the step goes on from that
equilibrium. Where Newton does not converge over a step, the same equations (the same
anchors) are solved at points inside the step in turn, as a continuation. With ``previous``
one call is one load step; without it the load path is the ramp from rest (couples and loads
scaled from 0 to 1) in ``steps`` steps. :func:`slip_onset` brackets the load factor at which
a contact first reaches |f_t| = mu f_n. :mod:`smoothcurve.reference.collocation` solves a rod
whose tip sticks on or slides along a wall by collocation (SciPy's solve_bvp), as an
independent check. With mu = 0 nothing of this runs: the solve is the frictionless one.

**Limits.** Contacts are points. A rod bent more tightly than an obstacle it lies on (its
curvature above 1/r there) wraps onto it with a distributed contact, which this does not
model; nor is there a way out for a rod threaded between overlapping obstacles. Such cases
end with ``converged=False`` after a bounded number of shots.
"""

from .elastica import ELASTICA_TABLE as ELASTICA_TABLE
from .elastica import elastica_tip as elastica_tip
from .exact import exact_rod as exact_rod
from .friction import SlipOnset as SlipOnset
from .friction import slip_onset as slip_onset
from .rod import Contact as Contact
from .rod import RodSolution as RodSolution

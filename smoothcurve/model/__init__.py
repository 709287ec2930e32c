"""The body model: curvature basis, segment, arm, kinematics, energy and equilibrium."""

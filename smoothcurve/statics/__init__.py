"""Forward statics: the equilibrium of given actuator forces among obstacles, its
derivatives, and the description of a shape."""

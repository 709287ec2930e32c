"""Foundations every layer uses: the jit with the package's options, input checks,
tolerances, trigonometry and the model names."""

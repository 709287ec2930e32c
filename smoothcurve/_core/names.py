"""Names and messages every layer shares: the curvature models, and one-line messages.

No JAX here: the command line reads these before it imports anything heavy.
"""

from __future__ import annotations

MODELS = ("global", "contact-adapted")  # the curvature models (smoothcurve.contact.adapted.MODEL)
DEFAULT_MODEL = "contact-adapted"  # the one whose plans hold on the exact rod


def model_for(model: str | None, follower_force: bool) -> str:
    """``model``, or by default (None) :data:`DEFAULT_MODEL`: "global" for a follower-force
    segment, which the contact-adapted model is not built for."""
    if model is not None:
        return model
    return "global" if follower_force else DEFAULT_MODEL


def one_line(text) -> str:
    """Text with its line breaks (newlines, and the others str.splitlines knows) as spaces."""
    return " ".join(str(text).splitlines())

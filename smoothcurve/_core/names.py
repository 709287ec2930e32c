"""Names and messages every layer shares: the curvature models, and one-line messages.

No JAX here: the command line reads these before it imports anything heavy.
"""

from __future__ import annotations

import enum


class Model(enum.StrEnum):
    """A curvature model: how each module's curvature is represented (docs/model.md).

    Every layer (statics, plans, batches, trajectories, replanning, plan Jacobians) takes one,
    as a member or as its name, and every result names the model that answered it. A member is
    its name (``Model.GLOBAL == "global"``), so it reads and writes as plain JSON.
    """

    GLOBAL = "global"
    CONTACT_ADAPTED = "contact-adapted"

    @property
    def splits_at_contacts(self) -> bool:
        """True where each module is split at its contacts into pieces (the contact-adapted
        model), whose shape is then a :class:`smoothcurve.model.pieces.Pieces`; False where a
        module is one polynomial of global modes q."""
        return self is Model.CONTACT_ADAPTED

    @property
    def description(self) -> str:
        if self.splits_at_contacts:
            return "each module split at its contacts into pieces, a Legendre polynomial each"
        return "one shifted-Legendre polynomial of curvature per module"


MODELS = tuple(m.value for m in Model)  # the names, for the command line and the TOML
DEFAULT_MODEL = Model.CONTACT_ADAPTED  # the one whose plans hold on the exact rod


def model_for(model: Model | str | None, follower_force: bool) -> Model:
    """``model`` as a :class:`Model`, or by default (None) :data:`DEFAULT_MODEL`: the global
    model for a follower-force segment, which the contact-adapted model is not built for.

    Raises:
        ValueError: an unknown model name.
    """
    if model is None:
        return Model.GLOBAL if follower_force else DEFAULT_MODEL
    try:
        return Model(model)
    except ValueError:
        raise ValueError(
            f"model must be one of {', '.join(map(repr, MODELS))}, got {model!r}"
        ) from None


def one_line(text) -> str:
    """Text with its line breaks (newlines, and the others str.splitlines knows) as spaces."""
    return " ".join(str(text).splitlines())

"""An arm of M bending modules stacked in series through rigid couplings (model.md §8)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import device_array
from .._core.validate import array_module, is_concrete
from .segment import Segment

_PARAMETERS = ("EI", "k_axial", "L0", "d")


@dataclasses.dataclass(frozen=True)
class Arm:
    """M planar bending modules in series, base to tip (a frozen pytree).

    Module j starts at the tip pose of module j - 1 (a rigid coupling of zero length), so the
    heading and the position are continuous at the joints and the curvature is not. Each module
    has its own actuator pair, acting between its base plate and its tip plate.

    Attributes:
        EI: bending stiffness of each module [N m^2], shape (M,), > 0.
        k_axial: axial stiffness of each module [N/m], shape (M,), > 0.
        L0: rest length of each module [m], shape (M,), > 0.
        d: actuator moment arm of each module [m], shape (M,), > 0.
        n_modes: curvature modes per module (static, shared by all modules).
        n_nodes: Gauss–Legendre nodes per module (static; default ``8 + 4 n_modes``).
        follower_force: must be False for M > 1: the follower variant (Appendix C) is built for
            one module only, and an arm asking for it is refused rather than silently changed.

    Build one with :meth:`from_segments` or :meth:`uniform`; ``arm.modules`` gives the modules
    back as :class:`Segment` objects. The configuration of an arm is Q of shape (M, n_modes + 1),
    row j = [alpha_j1 .. alpha_jn, L_j] of module j in its own frame, and a point along the arm is
    named by s in [0, M]: s = j + sigma is arc fraction sigma of module j (0-based).
    """

    EI: jax.Array
    k_axial: jax.Array
    L0: jax.Array
    d: jax.Array
    n_modes: int = 3
    n_nodes: int | None = None
    follower_force: bool = False

    def __post_init__(self):
        probe = Segment(n_modes=self.n_modes, n_nodes=self.n_nodes)  # checks the static fields
        object.__setattr__(self, "n_nodes", probe.n_nodes)
        if self.follower_force is not False:
            raise ValueError(
                "follower_force=True is built for one module only (a Segment); an Arm must use "
                "the main-text model (follower_force=False)"
            )
        if not is_concrete(tuple(getattr(self, f) for f in _PARAMETERS)):
            return  # rebuilt inside a trace: validated when it was made
        values = [np.atleast_1d(np.asarray(getattr(self, f), dtype=float)) for f in _PARAMETERS]
        if any(v.ndim != 1 for v in values) or len({v.shape for v in values}) != 1:
            shapes = ", ".join(f"{f} {v.shape}" for f, v in zip(_PARAMETERS, values, strict=True))
            raise ValueError(f"an Arm needs one value per module in each field, got {shapes}")
        if values[0].shape[0] < 1:
            raise ValueError("an Arm needs at least one module")
        for name, v in zip(_PARAMETERS, values, strict=True):
            for j, x in enumerate(v):
                if not np.isfinite(x) or x <= 0.0:
                    raise ValueError(
                        f"Arm module {j + 1}: {name} must be a finite positive number, got {x!r}"
                    )
            object.__setattr__(self, name, device_array(v))

    @classmethod
    def from_segments(cls, segments) -> Arm:
        """An arm of the given :class:`Segment` modules, base to tip.

        All must share ``n_modes`` and ``n_nodes`` and use the main-text model.
        """
        segments = tuple(segments)
        if not segments:
            raise ValueError("an Arm needs at least one module")
        for j, seg in enumerate(segments):
            if not isinstance(seg, Segment):
                raise TypeError(f"Arm module {j + 1} must be a Segment, got {type(seg).__name__}")
            for field in ("n_modes", "n_nodes"):
                if getattr(seg, field) != getattr(segments[0], field):
                    raise ValueError(
                        f"Arm module {j + 1}: {field} = {getattr(seg, field)} differs from "
                        f"module 1's {getattr(segments[0], field)}; all modules share it"
                    )
            if seg.follower_force and len(segments) > 1:
                raise ValueError(
                    f"Arm module {j + 1}: follower_force=True is built for one module only"
                )
        if len(segments) == 1 and segments[0].follower_force:
            raise ValueError("follower_force=True is built for a Segment; use the Segment itself")
        return cls(
            **{f: np.asarray([getattr(s, f) for s in segments], float) for f in _PARAMETERS},
            n_modes=segments[0].n_modes,
            n_nodes=segments[0].n_nodes,
        )

    @classmethod
    def uniform(cls, segment: Segment, M: int) -> Arm:
        """M identical modules, each a copy of ``segment``."""
        if not isinstance(M, int) or isinstance(M, bool) or M < 1:
            raise ValueError(f"an Arm needs an integer number of modules M >= 1, got {M!r}")
        return cls.from_segments([segment] * M)

    @property
    def M(self) -> int:
        """The number of modules."""
        return int(jnp.shape(self.EI)[0])

    @property
    def modules(self) -> tuple[Segment, ...]:
        """The modules as :class:`Segment` objects, base to tip (concrete arms only)."""
        return tuple(
            Segment(
                **{f: float(getattr(self, f)[j]) for f in _PARAMETERS},
                n_modes=self.n_modes,
                n_nodes=self.n_nodes,
            )
            for j in range(self.M)
        )

    @property
    def total_L0(self):
        """The arm's rest length [m], the sum of the modules' L0."""
        return jnp.sum(self.L0)

    def locate(self, s):
        """(module, sigma) of the arm coordinate s in [0, M]: s = module + sigma (0-based).

        s = M is the tip (module M - 1, sigma 1); an integer s < M is the base of that module.
        """
        xp = array_module(s)
        s = xp.asarray(s, dtype=float)
        j = xp.clip(xp.floor(s), 0, self.M - 1).astype(xp.int32)
        return j, s - j

    def replace(self, **changes) -> Arm:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(
    Arm,
    data_fields=list(_PARAMETERS),
    meta_fields=["n_modes", "n_nodes", "follower_force"],
)


def proto(arm) -> Segment:
    """A Segment with the arm's static fields: what the one-module kernels read of a module."""
    return Segment(n_modes=arm.n_modes, n_nodes=arm.n_nodes)

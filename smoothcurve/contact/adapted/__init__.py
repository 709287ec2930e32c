"""The contact-adapted model's equilibrium: each module split at its contacts into pieces.

A concentrated contact force makes the bending moment's slope jump at the contact, so the exact
curvature has a kink there (model.md §11), which one Legendre polynomial over the whole module
meets only slowly. The shape of this model is :mod:`smoothcurve.model.pieces`; here are its
equilibrium and solves:

- :mod:`.kernel`: the unknowns, the equalities and the compiled Gauss–Newton kernel;
- :mod:`.refine`: plans and statics from a shape of the global model, warm solves from a
  previous answer, and :class:`Refined`, an equilibrium of this model;
- :mod:`.starts`: every start of a multi-start solved in this model at once.
"""

from ...model.pieces import PIECE_EXTRA_MODES as PIECE_EXTRA_MODES
from ...model.pieces import Pieces as Pieces
from ...model.pieces import layout as layout
from ...model.pieces import piece_modes as piece_modes
from .kernel import PROXIMAL as PROXIMAL
from .kernel import Programs as Programs
from .kernel import compliance_kernel as compliance_kernel
from .kernel import configuration as configuration
from .kernel import equalities as equalities
from .kernel import evaluate as evaluate
from .kernel import gauss_newton as gauss_newton
from .kernel import objective as objective
from .kernel import run_program as run_program
from .kernel import sizes as sizes
from .kernel import solve_kernel as solve_kernel
from .kernel import start_vector as start_vector
from .kernel import unpack as unpack
from .kernel import vector as vector
from .refine import Refined as Refined
from .refine import bound_rounds as bound_rounds
from .refine import compliance_of as compliance_of
from .refine import drop_breaks as drop_breaks
from .refine import global_start as global_start
from .refine import judged as judged
from .refine import prefetch as prefetch
from .refine import refine_plan as refine_plan
from .refine import refine_statics as refine_statics
from .refine import resolve as resolve
from .refine import statics_from as statics_from
from .starts import answer_of as answer_of
from .starts import masked_equalities as masked_equalities
from .starts import prefetch_starts as prefetch_starts
from .starts import refine_starts as refine_starts
from .starts import refined_of as refined_of
from .starts import start_layout as start_layout

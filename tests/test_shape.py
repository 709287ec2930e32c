"""The one shape interface over both curvature models (smoothcurve.model.shape).

A contact-adapted shape whose pieces carry a global shape's curvature (split anywhere, each
piece the projection of the module's polynomial: exact, a polynomial keeps its degree on a
sub-arc) is the same curve, so every query of the interface must give the global answer.
"""

from __future__ import annotations

import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve._core.names import MODELS, Model, model_for
from smoothcurve.model.body import n_modules
from smoothcurve.model.pieces import Pieces, arcs, piece_modes, projected_modes
from smoothcurve.model.shape import ModesShape, PiecesShape, shape_of

ARM = sc.Arm.uniform(sc.Segment(n_modes=3), 3)
Q = np.array([[0.9, -0.3, 0.2, 0.31], [-0.4, 0.5, 0.1, 0.29], [1.2, 0.2, -0.3, 0.30]])
BREAKS = ((0, 0.35), (2, 0.2), (2, 0.7))  # (module, arc fraction): pieces 2, 1 and 3


def _split(b, Q, breaks) -> Pieces:
    modules = tuple(m for m, _ in breaks)
    c = np.array([c for _, c in breaks])
    owner, lo, hi = arcs(n_modules(b), modules, c)
    alpha = np.asarray(projected_modes(piece_modes(b), Q[owner, :-1], lo, hi))
    return Pieces(module=owner, sigma=np.column_stack([lo, hi]), alpha=alpha,
                  length=Q[owner, -1] * (hi - lo))  # fmt: skip


@pytest.fixture(scope="module")
def shapes():
    return ModesShape(ARM, Q), PiecesShape(ARM, _split(ARM, Q, BREAKS))


def test_split_pieces_are_the_same_curve(shapes):
    modes, pieces = shapes
    np.testing.assert_allclose(pieces.backbone(33), modes.backbone(33), atol=1e-12)
    np.testing.assert_allclose(pieces.module_tips(), modes.module_tips(), atol=1e-12)
    tip = np.asarray(sc.tip_pose(ARM, Q))
    np.testing.assert_allclose(pieces.module_tips()[-1], tip, atol=1e-12)
    # the chain of pieces is an arm the public functions take
    arm, Qp = pieces.chain()
    np.testing.assert_allclose(np.asarray(sc.tip_pose(arm, Qp)), tip, atol=1e-12)


def test_pose_at_a_break_is_the_global_point_and_heading(shapes):
    modes, pieces = shapes
    for module, sigma in BREAKS:
        p, phi = pieces.pose(module, sigma)
        p_ref = np.asarray(sc.point(ARM, Q, module + sigma))
        phi_ref = float(sc.heading(ARM, Q, module + sigma))
        np.testing.assert_allclose(p, p_ref, atol=1e-12)
        assert abs(phi - phi_ref) < 1e-12
        p2, phi2 = modes.pose(module, sigma)
        np.testing.assert_allclose(p2, p_ref, atol=1e-14)
        assert abs(phi2 - phi_ref) < 1e-14


def test_global_q_of_split_pieces_is_the_global_shape(shapes):
    _, pieces = shapes
    np.testing.assert_allclose(pieces.global_q(), Q, atol=1e-12)


def test_json_and_lines_name_each_models_shape(shapes):
    modes, pieces = shapes
    assert modes.module_json(1) == {"q": [float(v) for v in Q[1]]}
    js = pieces.module_json(2)
    assert [p["sigma"] for p in js["pieces"]] == [[0.0, 0.2], [0.2, 0.7], [0.7, 1.0]]
    assert js["length"] == pytest.approx(Q[2, -1], abs=1e-15)
    assert len(pieces.module_lines(2, "module 3 ")) == 3
    assert modes.model is Model.GLOBAL and pieces.model is Model.CONTACT_ADAPTED


def test_a_segment_is_one_module(shapes):
    seg = sc.Segment(n_modes=3)
    q = Q[0]
    modes = shape_of(seg, q)
    pieces = shape_of(seg, pieces=_split(seg, q[None], ((0, 0.6),)))
    np.testing.assert_allclose(pieces.backbone(17), modes.backbone(17), atol=1e-12)
    np.testing.assert_allclose(modes.module_tips()[0], np.asarray(sc.tip_pose(seg, q)), atol=1e-14)
    np.testing.assert_allclose(pieces.global_q(), q, atol=1e-12)
    with pytest.raises(ValueError, match="global modes q or its contact-adapted pieces"):
        shape_of(seg)


def test_models_are_members_with_their_names():
    assert MODELS == ("global", "contact-adapted")
    assert Model("global") is Model.GLOBAL and Model.CONTACT_ADAPTED == "contact-adapted"
    assert model_for(None, follower_force=False) is Model.CONTACT_ADAPTED
    assert model_for(None, follower_force=True) is Model.GLOBAL
    assert model_for("global", follower_force=False) is Model.GLOBAL
    with pytest.raises(ValueError, match="model must be one of 'global', 'contact-adapted'"):
        model_for("adapted", follower_force=False)

"""Obstacles of any convex shape (model.md §9): signed distances against closed forms, normals
against finite differences, one program for a mix of kinds, clear errors, the problem file,
and the statics and the dense check among walls and boxes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.contact.shapes import (
    Obstacles,
    gaps,
    min_gap_jit,
    outward_normal,
    signed_distance,
)
from smoothcurve.io.config import ConfigError, parse_problem

RNG = np.random.default_rng(7)
POINTS = RNG.uniform(-2.0, 2.0, size=(400, 2))


def _sd(shape):
    """signed_distance(shape, .) as one compiled program (eager, each of its jnp operations
    would compile one); the shape is concrete, so it is built into the program."""
    return jax.jit(lambda p: signed_distance(shape, p))


def _segment_distance(p, a, b):
    """|p - nearest point of the segment ab| by brute force (10^5 samples)."""
    t = np.linspace(0.0, 1.0, 100001)[:, None]
    return np.min(np.linalg.norm(p[None] - (a + t * (b - a)), axis=1))


def test_circle_and_halfplane_match_their_formulas():
    c, r = np.array([0.3, -0.2]), 0.45
    got = np.asarray(_sd(sc.Circle(c, r))(POINTS))
    np.testing.assert_allclose(got, np.linalg.norm(POINTS - c, axis=1) - r, atol=1e-14)
    n = np.array([1.0, 2.0]) / np.sqrt(5.0)
    got = np.asarray(_sd(sc.HalfPlane((0.1, 0.2), (1.0, 2.0)))(POINTS))
    np.testing.assert_allclose(got, (POINTS - [0.1, 0.2]) @ n, atol=1e-14)


def test_box_signed_distance_is_the_rotated_rectangle_formula():
    center, size, angle, rounding = np.array([0.4, 0.3]), np.array([0.8, 0.3]), 0.7, 0.05
    box = sc.Box(center, size, angle=angle, rounding=rounding)
    # the textbook rectangle SDF in the box's frame, then minus the rounding
    c, s = np.cos(angle), np.sin(angle)
    local = (POINTS - center) @ np.array([[c, -s], [s, c]])
    q = np.abs(local) - size / 2
    exact = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.max(q, axis=1), 0.0)
    got = np.asarray(_sd(box)(POINTS))
    np.testing.assert_allclose(got, exact - rounding, atol=1e-13)


def test_capsule_and_polygon_against_brute_force_distances():
    a, b, r = np.array([-0.5, 0.1]), np.array([0.6, 0.7]), 0.2
    got = np.asarray(_sd(sc.Capsule(a, b, r))(POINTS[:40]))
    want = [_segment_distance(p, a, b) - r for p in POINTS[:40]]
    np.testing.assert_allclose(got, want, atol=1e-9)
    verts = np.array([[0.0, 0.0], [1.0, -0.2], [1.3, 0.6], [0.4, 1.1], [-0.3, 0.5]])
    poly = sc.Polygon(verts, rounding=0.03)
    edges = list(zip(verts, np.roll(verts, -1, axis=0), strict=True))
    for p, g in zip(POINTS[:40], np.asarray(_sd(poly)(POINTS[:40])), strict=True):
        d = min(_segment_distance(p, e0, e1) for e0, e1 in edges)
        e = np.roll(verts, -1, axis=0) - verts
        inside = np.all(e[:, 0] * (p - verts)[:, 1] - e[:, 1] * (p - verts)[:, 0] > 0)
        np.testing.assert_allclose(g, (-d if inside else d) - 0.03, atol=1e-9)


@pytest.mark.parametrize(
    "shape",
    [
        sc.Circle((0.2, 0.1), 0.3),
        sc.HalfPlane((0.0, -0.5), (0.3, 1.0)),
        sc.Box((0.1, 0.2), (0.6, 0.4), angle=-0.4, rounding=0.02),
        sc.Polygon([(0.0, 0.0), (1.0, 0.0), (0.3, 0.8)]),
        sc.Capsule((-0.4, 0.0), (0.4, 0.3), 0.1),
    ],
    ids=lambda s: type(s).__name__,
)
def test_the_outward_normal_is_the_unit_gradient(shape):
    pts = POINTS[:60]
    n = np.asarray(jax.jit(lambda p: outward_normal(shape, p))(pts))
    sd = _sd(shape)  # one program for all five point sets (same shape)
    h = 1e-6
    fd = np.stack(
        [(np.asarray(sd(pts + h * e)) - np.asarray(sd(pts - h * e))) / (2 * h) for e in np.eye(2)],
        axis=1,
    )
    g = np.asarray(sd(pts))
    ok = np.abs(g) > 1e-3  # away from the boundary's corners, where g is not differentiable
    np.testing.assert_allclose(n[ok], fd[ok], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)


def test_a_mix_of_kinds_is_one_program_whatever_the_order():
    shapes = [
        sc.Circle((2.0, 0.0), 0.2),
        sc.Box((0.0, 2.0), (0.3, 0.2)),
        sc.HalfPlane((0, -1), (0, 1)),
    ]
    fn = jax.jit(jax.vmap(gaps, in_axes=(None, 0)))
    first = np.asarray(fn(Obstacles.from_list(shapes), jnp.asarray(POINTS)))
    second = np.asarray(fn(Obstacles.from_list(shapes[::-1]), jnp.asarray(POINTS)))
    assert fn._cache_size() == 1
    np.testing.assert_allclose(first, second[:, ::-1], atol=1e-14)


@pytest.mark.parametrize(
    "item, message",
    [
        (sc.Polygon([(0, 0), (0, 1), (1, 0)]), "clockwise"),
        (sc.Polygon([(0, 0), (1, 0), (2, 0)]), "degenerate"),
        (sc.Polygon([(0, 0), (1, 0), (1, 0), (0, 1)]), "degenerate"),
        (sc.Polygon([(0, 0), (2, 0), (1, 0.2), (2, 2), (0, 2)]), "not convex"),
        (sc.HalfPlane((0, 1), (0.0, 0.0)), "normal must be nonzero"),
        (sc.Box((1, 1), (0.0, 1.0)), "width"),
        (sc.Box((1, 1), (1.0, 1.0), rounding=-0.1), "rounding"),
        (sc.Circle((1, 1), -0.1), "radius"),
        (sc.Capsule((1, 1), (1, 1), 0.1), "zero length"),
        (sc.Circle((1, np.nan), 0.1), "finite"),
        ({"type": "ellipse", "center": [1, 1]}, "type must be one of"),
        ({"type": "box", "center": [1, 1]}, "missing key 'size'"),
        ({"type": "halfplane", "point": [0, 1], "normal": [0, 1], "radius": 1}, "unknown key"),
    ],
)
def test_bad_shapes_are_refused_with_a_clear_error(item, message):
    with pytest.raises(ValueError, match=message):
        Obstacles.from_list([item])


def test_an_obstacle_containing_the_base_is_refused_before_any_compile():
    seg = sc.Segment()
    for shape in (sc.HalfPlane((0.0, 0.1), (0.0, 1.0)), sc.Box((0.0, 0.0), (0.2, 0.2))):
        with pytest.raises(ValueError, match="contains the base"):
            sc.PlanningProblem(seg, [0.5, 0.5, 1.0], [shape])
        with pytest.raises(ValueError, match="contains the base"):
            sc.solve_statics(seg, [0.0, 1.0], [shape])


def test_a_target_inside_any_shape_is_refused():
    with pytest.raises(ValueError, match="inside obstacle 1"):
        sc.PlanningProblem(
            sc.Segment(),
            [0.5, 0.5, 1.0],
            [sc.Circle((2.0, 2.0), 0.1), sc.Box((0.5, 0.5), (0.2, 0.1), angle=0.3)],
        )


def _toml(obstacles: str) -> dict:
    import tomllib

    text = (
        "[segment]\nEI = 1.0\nk_axial = 300.0\nL0 = 1.0\nd = 0.05\n"
        "[target]\npose = [0.5, 0.5, 1.0]\n" + obstacles
    )
    return tomllib.loads(text)


def test_the_problem_file_takes_every_type_and_the_json_names_it():
    data = _toml(
        """
[[obstacles]]
center = [1.5, 1.5]
radius = 0.1
[[obstacles]]
type = "halfplane"
point = [0.0, -0.05]
normal = [0.0, 1.0]
[[obstacles]]
type = "box"
center = [1.0, -0.4]
size = [0.2, 0.1]
angle = 0.3
[[obstacles]]
type = "polygon"
vertices = [[1.0, 1.0], [1.2, 1.0], [1.1, 1.2]]
rounding = 0.01
[[obstacles]]
type = "capsule"
a = [-0.5, 0.5]
b = [-0.5, 1.0]
radius = 0.05
"""
    )
    problem, _ = parse_problem(data)
    written = problem.obstacles.to_json()
    assert [o["type"] for o in written] == ["circle", "halfplane", "box", "polygon", "capsule"]
    np.testing.assert_allclose(written[2]["size"], [0.2, 0.1], atol=1e-12)
    np.testing.assert_allclose(written[2]["angle"], 0.3, atol=1e-12)
    np.testing.assert_allclose(
        written[3]["vertices"], [[1.0, 1.0], [1.2, 1.0], [1.1, 1.2]], atol=1e-12
    )
    again = Obstacles.from_list(written)  # the JSON reads back as the same obstacles
    fn = jax.jit(jax.vmap(gaps, in_axes=(None, 0)))  # one program for both (same shapes)
    np.testing.assert_allclose(
        np.asarray(fn(again, POINTS)), np.asarray(fn(problem.obstacles, POINTS)), atol=1e-12
    )


@pytest.mark.parametrize(
    "table, message",
    [
        ('type = "box"\ncenter = [1.0, 1.0]\n', "obstacles\\[0\\].size: missing required key"),
        ('type = "wall"\npoint = [0.0, 1.0]\n', "obstacles\\[0\\].type: must be one of"),
        ('type = "halfplane"\npoint = [0.0, 1.0]\nnormal = [0.0]\n', "obstacles\\[0\\].normal"),
        ('type = "polygon"\nvertices = [[0.0, 1.0], [1.0, 1.0]]\n', "obstacles\\[0\\].vertices"),
        (
            'type = "box"\ncenter = [1.0, 1.0]\nsize = [0.1, 0.1]\nradius = 0.1\n',
            "radius: unknown key",
        ),
        ('type = "polygon"\nvertices = [[1.0, 1.0], [1.0, 2.0], [2.0, 1.0]]\n', "clockwise"),
    ],
)
def test_problem_file_errors_name_the_key(table, message):
    with pytest.raises(ConfigError, match=message):
        parse_problem(_toml("[[obstacles]]\n" + table))


def test_the_dense_check_finds_a_thin_box_between_samples():
    seg = sc.Segment()
    q = jnp.array([0.0, 0.0, 0.0, 1.0])  # straight along x from 0 to 1
    sliver = Obstacles.from_list([sc.Box((0.50025, 0.0), (2e-4, 0.1))])  # between two samples
    g, s, k = min_gap_jit(seg, q, sliver, 1001)  # min_gap compiled, not op by op
    assert float(g) == pytest.approx(-1e-4, abs=1e-9)  # the backbone runs through its middle
    assert float(s) == pytest.approx(0.50025, abs=1e-4)


@pytest.mark.slow
def test_statics_on_a_box_face_equals_statics_on_its_half_plane():
    """A contact on the flat face of a box is the same contact as on the face's line.

    Free, the forces bend the segment into an arc of radius 1 m whose heading is 0.5 rad at
    (sin 0.5, 1 - cos 0.5); a face along that tangent, moved 3 cm into the arc, holds it."""
    seg = sc.Segment()
    forces = np.array([0.0, 20.0])
    m = np.array([-np.sin(0.5), np.cos(0.5)])  # the face's outward normal
    p0 = np.array([np.sin(0.5), 1.0 - np.cos(0.5)]) + 0.03 * m
    on_box = sc.solve_statics(seg, forces, [sc.Box(p0 - 0.1 * m, (0.6, 0.2), angle=0.5)])
    on_wall = sc.solve_statics(seg, forces, [sc.HalfPlane(p0, m)])
    assert on_box.status == sc.StaticsStatus.SOLVED
    assert on_wall.status == sc.StaticsStatus.SOLVED
    assert len(on_box.contacts) == 1
    np.testing.assert_allclose(np.asarray(on_box.q), np.asarray(on_wall.q), atol=1e-9)
    sigma, force = on_box.contacts[0][:2]
    assert sigma == pytest.approx(on_wall.contacts[0][0], abs=1e-9)
    assert force == pytest.approx(on_wall.contacts[0][1], abs=1e-9)
    assert abs(force) > 0.5  # a real contact, not a graze
    # the whole backbone stays on the free side, and the contact sits on the face
    pts = np.asarray(sc.backbone(seg, on_box.q, 401))
    assert np.min((pts - p0) @ m) >= -1e-9
    assert float((np.asarray(sc.point(seg, on_box.q, sigma)) - p0) @ m) == pytest.approx(
        0.0, abs=1e-9
    )

"""Forward contact statics (issue 5), checked against exact references and the public model."""

import sys
from pathlib import Path

import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.planning.plan import Contact
from smoothcurve.planning.verify import verify
from smoothcurve.statics.solve import solve_statics, solve_statics_batch
from smoothcurve.statics.status import StaticsStatus
from smoothcurve.testing.scenarios import planted_suite

sys.path.insert(0, str(Path(__file__).parent))
from smoothcurve.reference import elastica_tip  # noqa: E402


@pytest.fixture(scope="module")
def planted():
    return planted_suite(1, seed=0)[0]


@pytest.fixture(scope="module")
def press():
    """One obstacle above an upward-bending arm; F2 - F1 presses the arm into it."""
    seg = sc.Segment()
    obs = sc.Obstacles.from_list([((0.45, 0.35), 0.1)])
    first = solve_statics(seg, [0.0, 40.0], obs)
    sols = [first]
    for f2 in (45.0, 50.0, 55.0, 60.0):
        sols.append(solve_statics(seg, [0.0, f2], obs, q0=sols[-1].q))
    return seg, obs, sols


def _contact_checks(seg, q, obs, contacts):
    """Repulsion, complementarity and tangency from the public model functions."""
    centers, radii = np.asarray(obs.centers), np.asarray(obs.radii)
    for s, f, k in contacts:
        p = np.asarray(sc.point(seg, q, s))
        phi = float(sc.heading(seg, q, s))
        n_out = (p - centers[k]) / np.linalg.norm(p - centers[k])
        lam = f * np.dot([np.sin(phi), -np.cos(phi)], n_out)
        gap = np.linalg.norm(p - centers[k]) - radii[k]
        assert lam > 0, "the contact force must push the backbone away from the obstacle"
        assert abs(gap) < 1e-10 * seg.L0
        assert abs(gap * lam) < 1e-9
    pts = np.asarray(sc.backbone(seg, q, 2001))
    dense = np.linalg.norm(pts[:, None, :] - centers[None], axis=-1) - radii[None]
    assert dense.min() > -1e-9 * seg.L0


def test_free_arc_is_exact():
    # no obstacles, no loads: exact arcs; one jit(vmap) call over forces also checks batching
    seg = sc.Segment()
    forces = np.array([[10.0, 30.0], [0.0, 10.0], [20.0, 0.0]])
    batch = solve_statics_batch(seg, forces)
    for f, sol in zip(forces, batch, strict=True):
        L = seg.L0 + f.sum() / seg.k_axial
        t = seg.d * (f[1] - f[0]) * L / seg.EI
        assert sol.status == StaticsStatus.SOLVED and sol.stable and sol.contacts == []
        np.testing.assert_allclose(sol.q, [t, 0, 0, L], atol=1e-10)
        tip = [L * np.sin(t) / t, L * (1 - np.cos(t)) / t, t]
        np.testing.assert_allclose(sol.tip_pose, tip, atol=1e-10)
        assert sol.residuals["equilibrium"] < 1e-10
    vmapped = solve_statics_batch(seg, forces, vectorize=True)
    for a, b in zip(vmapped, batch, strict=True):
        np.testing.assert_allclose(a.q, b.q, atol=1e-12)


@pytest.mark.parametrize(
    "n_modes, alpha, expected", [(3, 1.0, 8e-7), (3, 10.0, 1e-3), (6, 10.0, None)]
)
@pytest.mark.slow
def test_dead_tip_load_against_elastica(n_modes, alpha, expected):
    seg = sc.Segment(EI=1.0, L0=1.0, k_axial=1e12, n_modes=n_modes)
    loads = ([1.0], [[0.0, -alpha]])
    sol = solve_statics(seg, [0.0, 0.0], loads=loads)
    assert sol.status == StaticsStatus.SOLVED and sol.stable
    r = sc.equilibrium_residual(seg, sol.q, [0.0, 0.0], loads=loads)
    assert np.max(np.abs(np.asarray(r))) < 1e-10
    err = np.linalg.norm(sol.tip_pose[:2] - np.asarray(elastica_tip(alpha)[:2]))
    if expected is None:
        assert err <= 1e-5
    else:
        assert expected / 3 < err < expected * 3


@pytest.mark.slow
def test_planted_contact_is_recovered(planted):
    problem = planted.problem
    for shift in (0.05, -0.05):
        sol = solve_statics(
            problem.segment, planted.forces, problem.obstacles, q0=planted.q + shift
        )
        assert sol.status == StaticsStatus.SOLVED and sol.stable, sol.reason
        np.testing.assert_allclose(sol.q, planted.q, atol=1e-9)
        assert len(sol.contacts) == 1
        s, f, k = sol.contacts[0]
        assert k == 0
        assert abs(s - planted.contact_sigma) < 1e-9  # tangency located exactly, not a witness
        assert abs(f - planted.contact_force) < 1e-6
        r = sc.equilibrium_residual(problem.segment, sol.q, planted.forces, contacts=([s], [f]))
        assert np.max(np.abs(np.asarray(r))) < 1e-8
        _contact_checks(problem.segment, sol.q, problem.obstacles, sol.contacts)


@pytest.mark.slow
def test_planted_scenarios_are_held_stably():
    """The planted suite keeps only stable planted equilibria: the forward statics, started on
    the planted shape with the planted forces, holds it with a positive reduced-Hessian margin
    (without the filter, scenario 4 of seed 0 was a saddle, eigenvalue -0.038 N m)."""
    for s in planted_suite(6, seed=0):
        problem = s.problem
        sol = solve_statics(problem.segment, s.forces, problem.obstacles, q0=s.q)
        assert sol.status == StaticsStatus.SOLVED and sol.stable, sol.reason
        np.testing.assert_allclose(sol.q, s.q, atol=1e-9)
        seg = problem.segment
        assert sol.min_eigenvalue > 1e-2 * seg.EI / seg.L0
        np.testing.assert_allclose(sol.tip_pose, problem.target, atol=1e-9)


def test_pressing_harder_raises_the_contact_force(press):
    seg, obs, sols = press
    forces = []
    for f2, sol in zip((40.0, 45.0, 50.0, 55.0, 60.0), sols, strict=True):
        assert sol.status == StaticsStatus.SOLVED and sol.stable, sol.reason
        assert len(sol.contacts) == 1
        _contact_checks(seg, sol.q, obs, sol.contacts)
        r = sc.equilibrium_residual(
            seg, sol.q, [0.0, f2], contacts=([sol.contacts[0][0]], [sol.contacts[0][1]])
        )
        assert np.max(np.abs(np.asarray(r))) < 1e-8
        forces.append(sol.contacts[0][1])
    assert np.all(np.diff(forces) > 0), forces


def test_buckled_equilibrium_is_flagged_unstable():
    # a compressive dead tip load P L^2/EI = 4 > pi^2/4 on the straight arm: the straight shape
    # is an equilibrium (Newton stays on it by symmetry) but not a minimum
    seg = sc.Segment(EI=1.0, L0=1.0, k_axial=1e12)
    sol = solve_statics(seg, [0.0, 0.0], loads=([1.0], [[-4.0, 0.0]]))
    assert sol.status == StaticsStatus.SOLVED
    np.testing.assert_allclose(sol.q[:-1], 0.0, atol=1e-12)
    assert not sol.stable and "eigenvalue" in sol.reason


@pytest.mark.slow
def test_follower_force():
    seg = sc.Segment(EI=5.0, d=0.2, follower_force=True)
    forces = [0.0, 15.0]
    sol = solve_statics(seg, forces)  # no obstacles: Newton with load continuation
    assert sol.status == StaticsStatus.SOLVED and sol.stable, sol.reason
    assert abs(sol.q[1]) > 0.1  # the follower load bends it away from an arc
    r = sc.equilibrium_residual(seg, sol.q, forces)
    assert np.max(np.abs(np.asarray(r))) < 1e-10
    assert abs(float(sc.length_residual(seg, sol.q, forces))) < 1e-14
    # among obstacles: residual form, contacts added/dropped along the loading path
    obs = sc.Obstacles.from_list([((0.6, 0.3), 0.1)])
    pushes = []
    for f2 in (15.0, 20.0):
        sol = solve_statics(seg, [0.0, f2], obs)
        assert sol.status == StaticsStatus.SOLVED and len(sol.contacts) == 1
        assert not sol.stable and "not assessed" in sol.reason
        s, f, _ = sol.contacts[0]
        r = sc.equilibrium_residual(seg, sol.q, [0.0, f2], contacts=([s], [f]))
        assert np.max(np.abs(np.asarray(r))) < 1e-8
        _contact_checks(seg, sol.q, obs, sol.contacts)
        pushes.append(f)
    assert pushes[1] > pushes[0] > 0
    with pytest.raises(NotImplementedError, match="not batched"):
        solve_statics_batch(seg, [[0.0, 15.0]], obs)


def test_verify_a_planted_plan(planted):
    class FakePlan:  # the fields of PlanResult that verify reads
        problem = planted.problem
        forces = planted.forces
        q = planted.q
        tip_pose = np.asarray(sc.tip_pose(planted.problem.segment, planted.q))
        contacts = [Contact(planted.contact_sigma, planted.contact_force, 0)]

    v = verify(FakePlan())
    assert v.stable and v.reason == ""
    assert v.position_difference < 1e-10 and v.heading_difference < 1e-10


@pytest.mark.parametrize(
    "forces, match",
    [
        ([1.0], "shape"),
        ([1.0, 2.0, 3.0], "shape"),
        ([-1.0, 2.0], ">= 0"),
        ([np.nan, 1.0], "finite"),
    ],
)
def test_bad_forces(forces, match):
    with pytest.raises(ValueError, match=match):
        solve_statics(sc.Segment(), forces)


def test_bad_obstacles_and_loads():
    with pytest.raises(ValueError, match="contains the base"):
        solve_statics(sc.Segment(), [1.0, 2.0], [((0.0, 0.05), 0.1)])
    with pytest.raises(ValueError, match="radius"):
        solve_statics(sc.Segment(), [1.0, 2.0], [((0.5, 0.5), -0.1)])
    with pytest.raises(ValueError, match="finite"):
        solve_statics(sc.Segment(), [1.0, 2.0], loads=([1.0], [[np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        solve_statics(sc.Segment(), [1.0, 2.0], q0=[0.0, 1.0])


def test_statics_command_writes_json(tmp_path):
    import json

    from smoothcurve.cli import main

    toml = tmp_path / "p.toml"
    toml.write_text(
        "[segment]\nEI = 1.0\nk_axial = 300.0\nL0 = 1.0\nd = 0.05\n\n"
        "[[obstacles]]\ncenter = [0.45, 0.35]\nradius = 0.1\n"
    )
    out = tmp_path / "out.json"
    png = tmp_path / "out.png"
    argv = ["statics", str(toml), "--forces", "0", "40", "--json", str(out), "--plot", str(png)]
    assert main(argv) == 0
    assert png.stat().st_size > 5_000
    data = json.loads(out.read_text())
    assert {"status", "segment", "forces", "modules", "contacts", "tip_pose", "stable"} <= set(data)
    assert data["status"] == "solved" and len(data["contacts"]) == 1
    assert data["model"] == "contact-adapted" and "q" not in data  # the default model's shape
    (module,) = data["modules"]
    assert len(module["pieces"]) == 2
    assert all(np.isfinite(p["modes"]).all() and p["length"] > 0 for p in module["pieces"])


def test_statics_command_in_contact_lands_on_the_exact_rod(tmp_path, capsys):
    """The statics command with the default (contact-adapted) model, in contact: the README's
    `smoothcurve statics smoothcurve/examples/on_the_rod.toml --forces 0.164 51.444`, against
    the exact rod of model.md §11 (smoothcurve.reference.exact_rod). Measured: the tip 8.8e-8
    m and 1.3e-7 rad off the rod's (README: about 1e-7 m), the contact 2.1e-7 in s/L and 8.5e-7
    relative in the force."""
    import json

    pytest.importorskip("scipy")
    from smoothcurve.cli import main
    from smoothcurve.io.config import example_path
    from smoothcurve.reference import exact_rod

    forces = np.array([0.164, 51.444])
    out = tmp_path / "eq.json"
    argv = ["statics", str(example_path("on_the_rod")), "--forces", "0.164", "51.444"]
    assert main([*argv, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "piece sigma [0.0000, 0.2779]" in text and "\nq:" not in text  # the answering model
    data = json.loads(out.read_text())
    assert data["status"] == "solved" and data["model"] == "contact-adapted"
    assert data["schema"] == 2 and "q" not in data
    (module,) = data["modules"]
    assert "q" not in module and len(module["pieces"]) == 2
    np.testing.assert_allclose(module["tip_pose"], data["tip_pose"], rtol=0, atol=1e-12)
    L = 1.0 + forces.sum() / 300.0
    (obstacle,) = data["obstacles"]
    rod = exact_rod(L, 1.0, 0.05 * (forces[1] - forces[0]),
                    obstacles=[(tuple(obstacle["center"]), obstacle["radius"])])  # fmt: skip
    assert rod.converged and len(rod.contacts) == 1
    tip = np.asarray(data["tip_pose"])
    assert np.hypot(*(tip[:2] - rod.tip_pose[:2])) < 1e-6 * L
    assert abs(tip[2] - rod.tip_pose[2]) < 2e-6
    (contact,) = data["contacts"]
    assert contact["obstacle"] == 0 == rod.contacts[0].obstacle
    assert contact["sigma"] == pytest.approx(rod.contacts[0].s / L, abs=5e-6)
    assert abs(contact["force"]) == pytest.approx(rod.contacts[0].force, rel=1e-5)


@pytest.mark.slow
def test_batch_takes_one_guess_for_all_or_one_per_member(press):
    """q0 of solve_statics_batch: a single shape is the guess of every member, a stack of shapes
    one guess each; either way each member equals solve_statics from the same guess."""
    seg, obs, sols = press
    forces = np.array([[0.0, 45.0], [0.0, 50.0], [0.0, 55.0]])
    per_member = np.stack([s.q for s in sols[:3]])
    for q0 in (per_member, sols[1].q):
        batch = solve_statics_batch(seg, forces, obs, q0=q0)
        guesses = q0 if q0.ndim == 2 else [q0] * len(forces)
        for f, g, b in zip(forces, guesses, batch, strict=True):
            one = solve_statics(seg, f, obs, q0=g)
            assert b.status == one.status == StaticsStatus.SOLVED
            np.testing.assert_allclose(b.q, one.q, atol=1e-9)
    with pytest.raises(ValueError, match="2 guesses for 3 forces"):
        solve_statics_batch(seg, forces, obs, q0=per_member[:2])

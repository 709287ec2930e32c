"""Actuator model, bending module kinematics, CSV reading and calibration (issue 8)."""

import argparse
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import smoothcurve
from smoothcurve import actuators as act
from smoothcurve.actuators import Actuator, Module, psi_to_pa

DATA = Path(act.__file__).parent / "examples" / "calibration"
GEN = Path(__file__).resolve().parents[1] / "benchmarks" / "make_calibration_data.py"


def _generator():
    spec = importlib.util.spec_from_file_location("make_calibration_data", GEN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TRUE = _generator().TRUE


def recovered(value, sigma, true, rel=0.03, nsig=4.0) -> bool:
    """The acceptance check: within nsig reported sigmas and within rel of the true value."""
    if not (math.isfinite(value) and math.isfinite(sigma) and sigma > 0):
        return False
    err = abs(value - true)
    return err <= nsig * sigma and err <= rel * abs(true)


@pytest.fixture(scope="module")
def result():
    return act.calibrate(DATA)


@pytest.fixture(scope="module")
def raw():
    return act._load_dir(DATA)


# --- units and actuator ------------------------------------------------------------------------


def test_units():
    assert act.psi_to_pa(1.0) == pytest.approx(6894.757293168, rel=1e-15)
    assert act.pa_to_psi(act.psi_to_pa(12.5)) == pytest.approx(12.5, rel=1e-15)
    assert act.kpa_to_pa(2.0) == 2000.0
    assert act.pa_to_kpa(act.kpa_to_pa(3.25)) == pytest.approx(3.25)


def test_actuator_force_and_validation():
    a = Actuator(3e-4, 2000.0, 1600.0)
    p = psi_to_pa(20.0)
    assert a.force(p, 0.01, 0.002) == pytest.approx(p * 3e-4 - 20.0 - 3.2)
    assert a.blocked_force(p) == pytest.approx(p * 3e-4)
    assert a.free_extension(p) == pytest.approx(p * 3e-4 / 2000.0)
    assert a.force(p, a.free_extension(p)) == pytest.approx(0.0, abs=1e-12)
    assert a.time_constant == pytest.approx(0.8)
    for bad in (dict(area=0.0), dict(k=-1.0), dict(c=float("nan")), dict(c=float("inf"))):
        kw = dict(area=3e-4, k=2000.0, c=1600.0) | bad
        with pytest.raises(ValueError):
            Actuator(**kw)


def test_step_response_matches_rk4():
    a = Actuator(3e-4, 2000.0, 1600.0)
    t = np.linspace(0.0, 5.0, 201)
    p = psi_to_pa(40.0)
    closed = np.asarray(a.step_response(p, t))
    sim = np.asarray(a.simulate(t, np.full_like(t, p)))
    assert np.max(np.abs(closed - sim)) < 1e-8
    assert closed[-1] == pytest.approx(a.free_extension(p) * (1 - math.exp(-5 / 0.8)))
    # a pressure ramp P = r t (exact under the linear interpolation of samples)
    r = psi_to_pa(8.0)
    tau = a.time_constant
    ramp = (a.area * r / a.k) * (t - tau * -np.expm1(-t / tau))
    assert np.max(np.abs(np.asarray(a.simulate(t, r * t)) - ramp)) < 1e-8


def test_relaxation_closed_form():
    t = np.array([0.0, 0.8, 1e3])
    f = np.asarray(act.relaxation_force(t, 60.0, 40.0, 0.8))
    assert f == pytest.approx([60.0, 40.0 + 20.0 / math.e, 40.0])


# --- module -----------------------------------------------------------------------------------


def _module():
    seg = smoothcurve.Segment(EI=0.05, k_axial=800.0, L0=0.1, d=0.012, n_modes=1)
    return Module(seg, Actuator(3e-4, 2000.0, 1600.0))


def test_module_forces_and_tip_match_kinematics():
    m = _module()
    p1, p2 = psi_to_pa(10.0), psi_to_pa(25.0)
    n1, n2 = m.forces_from_pressures(p1, p2)
    assert (n1, n2) == pytest.approx((p1 * 3e-4, p2 * 3e-4))
    assert m.pressures_from_forces(n1, n2) == pytest.approx((p1, p2))
    L = float(m.length_from_pressures(p1, p2))
    theta = 0.012 * (n2 - n1) * L / 0.05
    tip = np.asarray(m.tip_pose_from_pressures(p1, p2))
    ref = np.asarray(smoothcurve.tip_pose(m.segment, np.array([theta, L])))
    assert tip == pytest.approx(ref, abs=1e-12)
    assert tip[0] == pytest.approx(L * math.sin(theta) / theta)
    assert tip[1] == pytest.approx(L * (1 - math.cos(theta)) / theta)
    # zero pressure: straight, rest length
    assert np.asarray(m.tip_pose_from_pressures(0.0, 0.0)) == pytest.approx([0.1, 0.0, 0.0])


def _r2(x, y):
    coef = np.polyfit(x, y, 1)
    res = y - np.polyval(coef, x)
    return 1.0 - np.sum(res**2) / np.sum((y - y.mean()) ** 2)


def test_no_load_linearity():
    m = _module()
    # bending: P1 + P2 fixed at 20 psi, P2 - P1 in +-2 psi (|theta| <~ 0.15 rad)
    diff = psi_to_pa(np.linspace(-2.0, 2.0, 21))
    mean = psi_to_pa(10.0)
    tip = np.asarray(m.tip_pose_from_pressures(mean - diff / 2, mean + diff / 2))
    assert np.max(np.abs(tip[:, 2])) < 0.2
    assert _r2(diff, tip[:, 2]) > 1 - 1e-12  # theta: exactly linear at fixed length
    assert _r2(diff, tip[:, 1]) > 0.999  # lateral offset: linear for small angles
    assert np.all(np.diff(tip[:, 1]) > 0)  # P2 > P1 bends to +z
    # extension: exactly linear in P1 + P2, slope A / k_axial, for any P2 - P1
    s = psi_to_pa(np.linspace(0.0, 40.0, 9))
    for dp in (0.0, psi_to_pa(3.0)):
        ext = np.asarray(m.length_from_pressures(s / 2 + dp, s / 2 - dp)) - 0.1
        assert ext == pytest.approx(3e-4 * s / 800.0, rel=1e-12, abs=1e-15)
        coef = np.polyfit(s, ext, 1)
        assert np.max(np.abs(ext - np.polyval(coef, s))) < 1e-14


# --- CSV --------------------------------------------------------------------------------------


def _write(tmp_path, text, name="blocked_force.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("pressure_psi,force\n0,0\n1,2\n2,4\n", 1, "missing column"),
        ("pressure_psi,force_N\n0,0\n1,abc\n2,4\n", 3, "not a number"),
        ("pressure_psi,force_N\n0,0\n1,nan\n2,4\n", 3, "not finite"),
        ("# comment\npressure_psi,force_N\n0,0\n-1,2\n2,4\n", 4, "negative pressure"),
        ("pressure_psi,force_N\n0,0\n1\n2,4\n", 3, "expected 2 fields"),
    ],
)
def test_bad_csv_names_file_and_line(tmp_path, text, line, fragment):
    p = _write(tmp_path, text)
    with pytest.raises(ValueError, match=fragment) as err:
        act.read_csv(p, ("pressure_psi", "force_N"))
    assert f"{p}:{line}:" in str(err.value)


def test_bad_csv_too_few_and_missing_file(tmp_path):
    p = _write(tmp_path, "pressure_psi,force_N\n0,0\n1,2\n")
    with pytest.raises(ValueError, match="need at least 3") as err:
        act.read_csv(p, ("pressure_psi", "force_N"))
    assert str(p) in str(err.value)
    with pytest.raises(ValueError, match="file not found"):
        act.read_csv(tmp_path / "nope.csv", ("a",))
    with pytest.raises(ValueError, match="blocked_force.csv: file not found"):
        act.calibrate(tmp_path / "empty")


# --- calibration ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["area", "k", "tau", "c", "EI", "k_axial", "L0"])
def test_calibration_recovers_true_parameters(result, name):
    v, s = result.params[name]
    assert recovered(v, s, TRUE[name]), (name, v, s, TRUE[name])


def test_calibration_residuals_match_noise(result):
    noise = _generator().NOISE
    assert result.rms["relaxation_N"] == pytest.approx(noise["relax_N"], rel=0.3)
    assert result.rms["module_theta_rad"] == pytest.approx(noise["theta_rad"], rel=0.3)
    assert result.rms["module_x_m"] == pytest.approx(noise["tip_m"], rel=0.3)
    assert result.rms["free_extension_m"] == pytest.approx(noise["extension_m"], rel=0.4)


def test_wrong_units_fail_the_check(raw):
    """Pressures in psi passed as Pa: the same acceptance check rejects A and EI, k_axial."""
    bf, mt = raw["blocked_force"], raw["module_tip"]
    good = act.fit_blocked_force(psi_to_pa(bf["pressure_psi"]), bf["force_N"])
    assert recovered(*good["area"], TRUE["area"])
    bad = act.fit_blocked_force(bf["pressure_psi"], bf["force_N"])
    assert not recovered(*bad["area"], TRUE["area"])
    fm = act.fit_module_tip(
        mt["p1_psi"], mt["p2_psi"], mt["x_m"], mt["z_m"], mt["theta_rad"], TRUE["area"], TRUE["d"]
    )
    assert not recovered(*fm["EI"], TRUE["EI"])
    assert not recovered(*fm["k_axial"], TRUE["k_axial"])


def test_swapped_pressures_fail_the_check(raw):
    """P1 and P2 swapped (a sign error in M_a): EI comes out negative and fails the check."""
    mt = raw["module_tip"]
    fm = act.fit_module_tip(
        psi_to_pa(mt["p2_psi"]),
        psi_to_pa(mt["p1_psi"]),
        mt["x_m"],
        mt["z_m"],
        mt["theta_rad"],
        TRUE["area"],
        TRUE["d"],
    )
    assert fm["EI"][0] < 0
    assert not recovered(*fm["EI"], TRUE["EI"])


def test_save_load_plot_and_command(result, tmp_path, capsys):
    out = tmp_path / "cal.json"
    act.save_calibration(result, out)
    back = act.load_calibration(out)
    assert back.params.keys() == result.params.keys()
    for k, v in result.params.items():
        assert back.params[k] == pytest.approx(v, rel=1e-14)
    assert back.actuator().area == pytest.approx(result.value("area"))
    assert back.segment().EI == pytest.approx(result.value("EI"))
    png = tmp_path / "cal.png"
    act.plot_calibration(back, png)
    assert png.stat().st_size > 10_000
    ns = argparse.Namespace(data_dir=str(tmp_path / "missing"), json=None, plot=None)
    assert act.calibrate_command(ns) == 2
    assert "error:" in capsys.readouterr().err


def test_generator_reproduces_committed_csvs(tmp_path):
    _generator().main(tmp_path)
    for name in act.FILES:
        assert (tmp_path / f"{name}.csv").read_text() == (DATA / f"{name}.csv").read_text()

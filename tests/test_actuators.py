"""Actuator model, bending module kinematics, CSV reading and calibration (issue 8)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import smoothcurve
from smoothcurve import actuators as act
from smoothcurve.actuators import Actuator, Module, psi_to_pa
from smoothcurve.actuators.calibration import _load_dir

DATA = Path(act.__file__).parents[1] / "examples" / "calibration"
GEN = Path(__file__).resolve().parents[1] / "benchmarks" / "make_calibration_data.py"


def _generator():
    spec = importlib.util.spec_from_file_location("make_calibration_data", GEN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TRUE = _generator().TRUE

# 1 psi = 1 lbf/in^2: the avoirdupois pound (0.45359237 kg, exact) under standard gravity
# (9.80665 m/s^2, exact) on a square inch (0.0254 m, exact).
PA_PER_PSI = 0.45359237 * 9.80665 / 0.0254**2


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
    return _load_dir(DATA)


# --- units and actuator ------------------------------------------------------------------------


def test_units():
    assert act.PA_PER_PSI == pytest.approx(PA_PER_PSI, rel=1e-12)
    assert act.psi_to_pa(1.0) == pytest.approx(PA_PER_PSI, rel=1e-12)
    assert act.psi_to_pa(37.5) == pytest.approx(37.5 * PA_PER_PSI, rel=1e-12)
    assert act.pa_to_psi(PA_PER_PSI) == pytest.approx(1.0, rel=1e-12)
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


def test_step_response_matches_closed_form_and_rk4():
    area, k, c = 3e-4, 2000.0, 1600.0
    a = Actuator(area, k, c)
    t = np.linspace(0.0, 5.0, 201)
    p = 40.0 * PA_PER_PSI
    # P A - k z - c dz/dt = 0 from rest: z(t) = (P A / k) (1 - exp(-k t / c)).
    closed = p * area / k * (1.0 - np.exp(-k * t / c))
    np.testing.assert_allclose(a.step_response(p, t), closed, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(a.simulate(t, np.full_like(t, p)), closed, rtol=0, atol=1e-8)
    # a pressure ramp P = r t: z = (A r / k) (t - (c/k) (1 - exp(-k t / c))), and the RK4 is
    # exact for it up to its truncation error (the samples are linearly interpolated)
    r = 8.0 * PA_PER_PSI
    ramp = (area * r / k) * (t - c / k * (1.0 - np.exp(-k * t / c)))
    np.testing.assert_allclose(a.simulate(t, r * t), ramp, rtol=0, atol=1e-8)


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
    area, EI, k_axial, L0, d = 3e-4, 0.05, 800.0, 0.1, 0.012
    p1, p2 = 10.0 * PA_PER_PSI, 25.0 * PA_PER_PSI
    n1, n2 = m.forces_from_pressures(p1, p2)
    assert (n1, n2) == pytest.approx((p1 * area, p2 * area), rel=1e-14)
    assert m.pressures_from_forces(n1, n2) == pytest.approx((p1, p2), rel=1e-14)
    # model.md sections 2, 3 and 7: L = L0 + N_a / k_axial, M_a = d (N_a2 - N_a1) and the arc
    # angle theta = M_a L / EI
    L = L0 + (n1 + n2) / k_axial
    theta = d * (n2 - n1) * L / EI
    assert float(m.length_from_pressures(p1, p2)) == pytest.approx(L, rel=1e-14)
    tip = np.asarray(m.tip_pose_from_pressures(p1, p2))
    arc = [L * math.sin(theta) / theta, L * (1 - math.cos(theta)) / theta, theta]
    assert tip == pytest.approx(arc, rel=1e-13, abs=1e-15)
    # the segment's own kinematics agree with the arc
    ref = np.asarray(smoothcurve.tip_pose(m.segment, np.array([theta, L])))
    assert ref == pytest.approx(arc, rel=1e-12, abs=1e-15)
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
    with pytest.raises(ValueError, match="nope.csv: no such file"):
        act.read_csv(tmp_path / "nope.csv", ("a",))
    with pytest.raises(ValueError, match="blocked_force.csv: no such file"):
        act.calibrate(tmp_path / "empty")
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"pressure_psi,force_N\n0,0\n1,2\xb0\n2,4\n")
    with pytest.raises(ValueError, match="latin.csv: not UTF-8"):
        act.read_csv(latin, ("pressure_psi", "force_N"))


# --- bench data from closed forms written here ---------------------------------------------------
#
# The example CSVs are made by benchmarks/make_calibration_data.py from the package's own model
# functions, so a model error shared by the generator and the fit could not show in a fit of them.
# These closed forms use no smoothcurve code: they make a second data set (its own truth and
# noise) and check the example data against the generator's documented truth.

# The test's own bench truth. The relaxation is a standard linear solid held at z0: the main
# spring k in parallel with a Maxwell arm (spring k2, and a damper that gives the piston's time
# constant c / k, the calibration's documented assumption): F0 = (k + k2) z0, F_inf = k z0.
BENCH = dict(area=2.5e-4, k=1500.0, c=900.0, k2=500.0, z0=0.03, EI=0.04, k_axial=600.0, L0=0.12)
BENCH_D = 0.01
BENCH_TRUE = {
    "area": BENCH["area"],
    "k": BENCH["k"],
    "tau": BENCH["c"] / BENCH["k"],
    "c": BENCH["c"],
    "F0": (BENCH["k"] + BENCH["k2"]) * BENCH["z0"],
    "F_inf": BENCH["k"] * BENCH["z0"],
    "EI": BENCH["EI"],
    "k_axial": BENCH["k_axial"],
    "L0": BENCH["L0"],
}
BENCH_NOISE = {"force_N": 0.15, "extension_m": 1.5e-4, "relax_N": 0.08, "tip_m": 1.5e-4}
BENCH_NOISE["theta_rad"] = 4e-3


def _blocked_force(p_psi, area):
    """F = P A."""
    return p_psi * PA_PER_PSI * area


def _free_extension(p_psi, area, k):
    """The static limit of P A - k z - c dz/dt = 0: z = P A / k."""
    return p_psi * PA_PER_PSI * area / k


def _relaxation(t, k, k2, c, z0):
    """Standard linear solid at held extension z0, relaxing with tau = c / k."""
    return k * z0 + k2 * z0 * np.exp(-k * t / c)


def _module_tip(p1_psi, p2_psi, area, EI, k_axial, L0, d):
    """No-load tip (x, z, theta): the arc of model.md section 7 with M_a = d (N_a2 - N_a1) and
    L = L0 + N_a / k_axial (sections 2-3); x = L sin(theta)/theta, z = L (1 - cos theta)/theta."""
    n1, n2 = p1_psi * PA_PER_PSI * area, p2_psi * PA_PER_PSI * area
    L = L0 + (n1 + n2) / k_axial
    theta = d * (n2 - n1) * L / EI
    bent = theta != 0
    t = np.where(bent, theta, 1.0)
    x = np.where(bent, L * np.sin(t) / t, L)
    z = np.where(bent, L * (1.0 - np.cos(t)) / t, 0.0)
    return x, z, theta


def _closed_forms(raw, true, d):
    """The noise-free value of every measured column of ``raw`` under the parameters ``true``."""
    bf, fe, rx, mt = (
        raw[k] for k in ("blocked_force", "free_extension", "relaxation", "module_tip")
    )
    k2 = true["F0"] / true["F_inf"] * true["k"] - true["k"]  # F0 / F_inf = (k + k2) / k
    x, z, th = _module_tip(
        mt["p1_psi"], mt["p2_psi"], true["area"], true["EI"], true["k_axial"], true["L0"], d
    )
    return {
        "blocked_force_N": _blocked_force(bf["pressure_psi"], true["area"]),
        "free_extension_m": _free_extension(fe["pressure_psi"], true["area"], true["k"]),
        "relaxation_N": _relaxation(
            rx["time_s"], true["k"], k2, true["c"], true["F_inf"] / true["k"]
        ),
        "module_x_m": x,
        "module_z_m": z,
        "module_theta_rad": th,
    }


def _measured(raw):
    bf, fe, rx, mt = (
        raw[k] for k in ("blocked_force", "free_extension", "relaxation", "module_tip")
    )
    return {
        "blocked_force_N": bf["force_N"],
        "free_extension_m": fe["extension_m"],
        "relaxation_N": rx["force_N"],
        "module_x_m": mt["x_m"],
        "module_z_m": mt["z_m"],
        "module_theta_rad": mt["theta_rad"],
    }


def _rms(r):
    return float(np.sqrt(np.mean(np.square(r))))


# residual group -> key of its noise level
NOISE_KEY = {
    "blocked_force_N": "force_N",
    "free_extension_m": "extension_m",
    "relaxation_N": "relax_N",
    "module_x_m": "tip_m",
    "module_z_m": "tip_m",
    "module_theta_rad": "theta_rad",
}


def _write_csv(path, columns):
    names = list(columns)
    rows = [",".join(names)]
    rows += [",".join(repr(float(v)) for v in row) for row in zip(*columns.values(), strict=True)]
    path.write_text("\n".join(rows) + "\n")


def _bench_raw(seed=20260611):
    rng = np.random.default_rng(seed)
    p = np.linspace(0.0, 40.0, 17)
    t = np.linspace(0.0, 4.0, 81)  # 6.7 tau
    g = np.linspace(0.0, 35.0, 8)
    p1, p2 = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    raw = {
        "blocked_force": {"pressure_psi": p, "force_N": None},
        "free_extension": {"pressure_psi": p, "extension_m": None},
        "relaxation": {"time_s": t, "force_N": None},
        "module_tip": {"p1_psi": p1, "p2_psi": p2, "x_m": None, "z_m": None, "theta_rad": None},
        "module_geometry": {"d_m": np.array([BENCH_D])},
    }
    clean = _closed_forms(raw, BENCH_TRUE, BENCH_D)
    slots = {
        "blocked_force_N": ("blocked_force", "force_N"),
        "free_extension_m": ("free_extension", "extension_m"),
        "relaxation_N": ("relaxation", "force_N"),
        "module_x_m": ("module_tip", "x_m"),
        "module_z_m": ("module_tip", "z_m"),
        "module_theta_rad": ("module_tip", "theta_rad"),
    }
    for group, (name, col) in slots.items():
        sigma = BENCH_NOISE[NOISE_KEY[group]]
        raw[name][col] = clean[group] + rng.normal(0.0, sigma, clean[group].size)
    return raw


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """(raw data, calibration) of the closed-form bench data, written as CSVs and calibrated."""
    raw = _bench_raw()
    out = tmp_path_factory.mktemp("bench")
    for name, columns in raw.items():
        _write_csv(out / f"{name}.csv", columns)
    return raw, act.calibrate(out)


@pytest.fixture(params=["closed_form", "example"])
def dataset(request):
    """(raw, calibration, truth, noise, d) for the closed-form bench data and the example CSVs."""
    if request.param == "closed_form":
        raw, cal = request.getfixturevalue("bench")
        return raw, cal, BENCH_TRUE, BENCH_NOISE, BENCH_D
    gen = _generator()
    cal = request.getfixturevalue("result")
    return request.getfixturevalue("raw"), cal, TRUE, gen.NOISE, TRUE["d"]


# --- calibration ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["area", "k", "tau", "c", "F0", "F_inf", "EI", "k_axial", "L0"])
def test_calibration_recovers_true_parameters(dataset, name):
    _, cal, truth, _, _ = dataset
    v, s = cal.params[name]
    assert recovered(v, s, truth[name]), (name, v, s, truth[name])


def test_module_sigmas_include_the_area_uncertainty(bench):
    """The module data see EI and k_axial only as A/EI and A/k_axial, so their sigma includes
    value * sigma_A / A (it dominates them on this bench data, by 1.3x to 10x)."""
    _, cal = bench
    area_rel = cal.sigma("area") / cal.value("area")
    for name in ("EI", "k_axial"):
        assert cal.sigma(name) >= abs(cal.value(name)) * area_rel, name


# Chi-square bounds: a group of N residuals with noise sigma and p effective fitted parameters
# has N rms^2 / sigma^2 ~ chi2(N - p) (exactly for the linear fits, to first order for the
# others), so rms/sigma is near sqrt((N - p)/N). Two-sided, 1e-3 per group, the band on
# rms/sigma is 0.46 .. 1.56 for N = 17, 0.51 .. 1.50 for N = 21, 0.71 .. 1.29 for N = 64,
# 0.74 .. 1.26 for N = 81 and 0.76 .. 1.22 for N = 101. With the data fixed by a seed the check
# is deterministic; it fails for a misstated noise level beyond those factors, or a systematic
# misfit of rms above about 1.2 sigma (N = 17, 21), 0.8 sigma (N = 64, 81), 0.7 sigma (N = 101).
ALPHA = 1e-3


def _chi2_band(n, dof):
    """(low, high) bounds on rms / sigma for n residuals with dof degrees of freedom."""
    low, high = stats.chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], dof)
    return math.sqrt(low / n), math.sqrt(high / n)


def _module_hat_traces(mt, truth, d, noise):
    """Effective parameters per module residual group (x, z, theta): the sums over each group of
    the diagonal of the weighted hat matrix H = Jw (Jw^T Jw)^-1 Jw^T of the 3-parameter fit, Jw
    by central differences of the closed form (weights 1 / sigma). They add up to 3."""
    names = ("EI", "k_axial", "L0")
    q = np.array([truth[n] for n in names])
    w = np.array([noise["tip_m"], noise["tip_m"], noise["theta_rad"]])

    def model(q):
        out = _module_tip(mt["p1_psi"], mt["p2_psi"], truth["area"], *q, d)
        return np.concatenate([v / s for v, s in zip(out, w, strict=True)])

    cols = []
    for i in range(3):
        h = 1e-6 * q[i]
        e = np.zeros(3)
        e[i] = h
        cols.append((model(q + e) - model(q - e)) / (2 * h))
    jw = np.column_stack(cols)
    diag = np.sum((jw @ np.linalg.inv(jw.T @ jw)) * jw, axis=1)
    return diag.reshape(3, -1).sum(axis=1)


def test_calibration_residuals_match_noise(dataset):
    raw, cal, truth, noise, d = dataset
    n = {k: v.size for k, v in _measured(raw).items()}
    traces = _module_hat_traces(raw["module_tip"], truth, d, noise)
    fitted = {  # effective fitted parameters in each residual group
        "blocked_force_N": 1,  # A
        "free_extension_m": 1,  # A / k
        "relaxation_N": 3,  # F0, F_inf, tau
        "module_x_m": traces[0],
        "module_z_m": traces[1],
        "module_theta_rad": traces[2],
    }
    assert sum(traces) == pytest.approx(3.0, rel=1e-6)
    assert set(cal.rms) == set(fitted)
    for group, p in fitted.items():
        ratio = cal.rms[group] / noise[NOISE_KEY[group]]
        low, high = _chi2_band(n[group], n[group] - p)
        assert low <= ratio <= high, (
            group,
            ratio,
            (low, high),
            math.sqrt((n[group] - p) / n[group]),
        )


def test_example_data_follow_the_closed_forms(raw):
    """The example CSVs minus the closed forms at the generator's documented truth are its noise:
    N rms^2 / sigma^2 ~ chi2(N) (nothing fitted). A model error shared by the generator and the
    calibration would show here, not in a fit of those data."""
    noise = _generator().NOISE
    clean = _closed_forms(raw, TRUE, float(raw["module_geometry"]["d_m"][0]))
    for group, data in _measured(raw).items():
        ratio = _rms(data - clean[group]) / noise[NOISE_KEY[group]]
        low, high = _chi2_band(data.size, data.size)
        assert low <= ratio <= high, (group, ratio, (low, high))


def test_blocked_force_residual_is_the_projected_noise(dataset):
    """Why the example's blocked-force residual is 0.68 sigma: its noise draw is. The fit F = A P
    is linear, so its residual is exactly the noise e = F - A_true P less its projection on P,
    r = e - P (P.e)/(P.P), and rms(r) ~ rms(e) sqrt((N-1)/N). The example's 21 draws of
    N(0, 0.2 N) have rms 0.136 N (P(chi2_21 <= 9.7) = 2%), a chance low, not a fitting error."""
    raw, cal, truth, noise, _ = dataset
    for name, col, key, slope in [
        ("blocked_force", "force_N", "blocked_force_N", truth["area"]),
        ("free_extension", "extension_m", "free_extension_m", truth["area"] / truth["k"]),
    ]:
        p = raw[name]["pressure_psi"] * PA_PER_PSI
        e = raw[name][col] - slope * p
        if truth is TRUE and name == "blocked_force":
            assert _rms(e) / noise["force_N"] == pytest.approx(0.680, abs=0.001)
        projected = e - p * np.dot(p, e) / np.dot(p, p)
        assert cal.rms[key] == pytest.approx(_rms(projected), rel=1e-9), key
        fit = (
            act.fit_blocked_force(p, raw[name][col])
            if name == "blocked_force"
            else act.fit_free_extension(p, raw[name][col], truth["area"])
        )
        np.testing.assert_allclose(
            fit.residuals, projected, rtol=0, atol=1e-9 * noise[NOISE_KEY[key]]
        )


def test_wrong_units_fail_the_check(bench):
    """Pressures in psi passed as Pa: the same acceptance check rejects A and EI, k_axial."""
    raw, _ = bench
    bf, mt = raw["blocked_force"], raw["module_tip"]
    good = act.fit_blocked_force(bf["pressure_psi"] * PA_PER_PSI, bf["force_N"])
    assert recovered(*good["area"], BENCH_TRUE["area"])
    bad = act.fit_blocked_force(bf["pressure_psi"], bf["force_N"])
    assert not recovered(*bad["area"], BENCH_TRUE["area"])
    args = (mt["x_m"], mt["z_m"], mt["theta_rad"], BENCH_TRUE["area"], BENCH_D)
    fm = act.fit_module_tip(mt["p1_psi"], mt["p2_psi"], *args)
    assert not recovered(*fm["EI"], BENCH_TRUE["EI"])
    assert not recovered(*fm["k_axial"], BENCH_TRUE["k_axial"])


def test_swapped_pressures_fail_the_check(bench):
    """P1 and P2 swapped (a sign error in M_a): EI comes out negative and fails the check."""
    raw, _ = bench
    mt = raw["module_tip"]
    fm = act.fit_module_tip(
        mt["p2_psi"] * PA_PER_PSI,
        mt["p1_psi"] * PA_PER_PSI,
        mt["x_m"],
        mt["z_m"],
        mt["theta_rad"],
        BENCH_TRUE["area"],
        BENCH_D,
    )
    assert fm["EI"][0] < 0
    assert not recovered(*fm["EI"], BENCH_TRUE["EI"])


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
    from smoothcurve.cli import main

    assert main(["calibrate", str(tmp_path / "missing")]) == 2
    assert "error:" in capsys.readouterr().err
    # a file that is not a calibration is named in one line
    out.write_text('{"params": {"area": 1}}')
    with pytest.raises(ValueError, match="not a calibration"):
        act.load_calibration(out)


def test_generator_reproduces_committed_csvs(tmp_path):
    _generator().main(tmp_path)
    for name in act.FILES:
        assert (tmp_path / f"{name}.csv").read_text() == (DATA / f"{name}.csv").read_text()

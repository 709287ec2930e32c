"""Plans and statics in pressure units, through a module calibration (issue 8)."""

import json
from pathlib import Path

import numpy as np
import pytest

from smoothcurve import actuators
from smoothcurve.cli import main
from smoothcurve.io.config import ConfigError, example_path, parse_problem

# 1 psi = 1 lbf/in^2, from its definition: the avoirdupois pound (0.45359237 kg, exact) under
# standard gravity (9.80665 m/s^2, exact) on a square inch (0.0254 m, exact).
PSI = 0.45359237 * 9.80665 / 0.0254**2
CAL_DIR = Path(actuators.__file__).parents[1] / "examples" / "calibration"


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    result = actuators.calibrate(CAL_DIR)
    path = tmp_path_factory.mktemp("cal") / "calibration.json"
    actuators.save_calibration(result, path)
    return path, float(result.value("area"))


def _config(**actuator_keys):
    return {
        "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
        "actuators": actuator_keys,
        "target": {"pose": [0.3, 0.75, 2.67]},
    }


def test_pa_per_psi_follows_its_definition():
    np.testing.assert_allclose(actuators.PA_PER_PSI, PSI, rtol=1e-12)
    np.testing.assert_allclose(actuators.psi_to_pa(40.0), 40.0 * PSI, rtol=1e-12)
    np.testing.assert_allclose(actuators.pa_to_psi(275e3), 275e3 / PSI, rtol=1e-12)


def test_pressure_bound_becomes_a_force_bound():
    area = 3e-4
    problem, settings = parse_problem(_config(pressure_max=40.0, units="psi"), area=area)
    # rtol 1e-12: the package's PA_PER_PSI is the definition rounded to 13 digits (5e-14)
    np.testing.assert_allclose(float(problem.force_max), area * 40.0 * PSI, rtol=1e-12)
    assert settings["units"] == "psi"
    problem, _ = parse_problem(_config(pressure_max=275.0, units="kPa"), area=area)
    np.testing.assert_allclose(float(problem.force_max), area * 275e3, rtol=1e-14)
    with pytest.raises(ConfigError, match="actuators.pressure_max: .*calibration"):
        parse_problem(_config(pressure_max=40.0))
    with pytest.raises(ConfigError, match="not both"):
        parse_problem(_config(pressure_max=40.0, force_max=60.0), area=area)
    with pytest.raises(ConfigError, match="actuators.units"):
        parse_problem(_config(pressure_max=40.0, units="bar"), area=area)


@pytest.mark.slow
def test_cli_plan_and_statics_report_pressures(calibration, tmp_path, capsys):
    cal, area = calibration
    text = (
        example_path("behind_obstacle")
        .read_text()
        .replace("force_max = 60.0   # N per actuator", 'pressure_max = 40.0\nunits = "psi"')
    )
    problem = tmp_path / "p.toml"
    problem.write_text(text)
    out = tmp_path / "plan.json"
    assert (
        main(["plan", str(problem), "--starts", "8", "--calibration", str(cal), "--json", str(out)])
        == 0
    )
    d = json.loads(out.read_text())
    p = d["pressures"]
    assert p["units"] == "psi"
    np.testing.assert_allclose(p["P1"] * PSI * area, d["forces"]["N_a1"], rtol=1e-12)
    np.testing.assert_allclose(p["P2"] * PSI * area, d["forces"]["N_a2"], rtol=1e-12)
    assert "pressures: P1 =" in capsys.readouterr().out
    # the planned pressures, applied through the statics, hold the planned shape
    st = tmp_path / "statics.json"
    assert (
        main(
            [
                "statics",
                str(problem),
                "--pressures",
                str(p["P1"]),
                str(p["P2"]),
                "--calibration",
                str(cal),
                "--json",
                str(st),
            ]
        )
        == 0
    )
    s = json.loads(st.read_text())
    np.testing.assert_allclose(s["tip_pose"], d["tip_pose"], atol=1e-6)
    assert main(["statics", str(problem), "--pressures", "1", "2"]) == 2
    assert "--calibration" in capsys.readouterr().err

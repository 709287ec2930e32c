"""Write the example calibration CSVs in smoothcurve/examples/calibration/.

True parameters (SI): A = 3e-4 m^2, k = 2000 N/m, tau = 0.8 s (c = k tau = 1600 N s/m),
EI = 0.05 N m^2, k_axial = 800 N/m, d = 0.012 m, L0 = 0.1 m. Pressures 0–40 psi.
Gaussian noise (1 sigma): blocked force 0.2 N; free extension 0.2 mm; relaxation force 0.1 N
(extension held at z0 = 0.02 m: F_inf = k z0 = 40 N, F0 = 60 N); module tip x, z 0.2 mm and
theta 0.005 rad. numpy default_rng seed 20261212.

    python benchmarks/make_calibration_data.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smoothcurve.actuators import Actuator, Module, psi_to_pa, relaxation_force
from smoothcurve.model.segment import Segment

TRUE = {
    "area": 3e-4,
    "k": 2000.0,
    "tau": 0.8,
    "c": 2000.0 * 0.8,
    "EI": 0.05,
    "k_axial": 800.0,
    "d": 0.012,
    "L0": 0.1,
    "F0": 60.0,
    "F_inf": 40.0,
}
NOISE = {"force_N": 0.2, "extension_m": 2e-4, "relax_N": 0.1, "tip_m": 2e-4, "theta_rad": 5e-3}
SEED = 20261212


def _write(path: Path, header, columns) -> None:
    rows = [",".join(header)]
    rows += [",".join(f"{v:.10g}" for v in row) for row in zip(*columns, strict=True)]
    path.write_text("\n".join(rows) + "\n")


def main(out: Path) -> None:
    rng = np.random.default_rng(SEED)
    out.mkdir(parents=True, exist_ok=True)
    act = Actuator(TRUE["area"], TRUE["k"], TRUE["c"])
    p = np.linspace(0.0, 40.0, 21)
    f = np.asarray(act.blocked_force(psi_to_pa(p))) + rng.normal(0, NOISE["force_N"], p.size)
    _write(out / "blocked_force.csv", ("pressure_psi", "force_N"), (p, f))
    z = np.asarray(act.free_extension(psi_to_pa(p))) + rng.normal(0, NOISE["extension_m"], p.size)
    _write(out / "free_extension.csv", ("pressure_psi", "extension_m"), (p, z))
    t = np.linspace(0.0, 5.0, 101)
    fr = np.asarray(relaxation_force(t, TRUE["F0"], TRUE["F_inf"], TRUE["tau"]))
    fr = fr + rng.normal(0, NOISE["relax_N"], t.size)
    _write(out / "relaxation.csv", ("time_s", "force_N"), (t, fr))
    seg = Segment(EI=TRUE["EI"], k_axial=TRUE["k_axial"], L0=TRUE["L0"], d=TRUE["d"], n_modes=1)
    mod = Module(seg, act)
    g = np.linspace(0.0, 40.0, 9)
    p1, p2 = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    tip = np.asarray(mod.tip_pose_from_pressures(psi_to_pa(p1), psi_to_pa(p2)))
    x = tip[:, 0] + rng.normal(0, NOISE["tip_m"], p1.size)
    zt = tip[:, 1] + rng.normal(0, NOISE["tip_m"], p1.size)
    th = tip[:, 2] + rng.normal(0, NOISE["theta_rad"], p1.size)
    _write(
        out / "module_tip.csv", ("p1_psi", "p2_psi", "x_m", "z_m", "theta_rad"), (p1, p2, x, zt, th)
    )
    _write(out / "module_geometry.csv", ("d_m",), ([TRUE["d"]],))
    print(f"wrote calibration CSVs to {out}")


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else root / "smoothcurve/examples/calibration")

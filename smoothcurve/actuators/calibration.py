"""Calibration of an actuator and a module from bench data: reading the CSV files, the
least-squares fits, :class:`CalibrationResult` and :func:`calibrate`, and saving, loading
and plotting a calibration. The file formats are described in :mod:`smoothcurve.actuators`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..io.files import FileError, read_text, save_figure, write_text
from ..model.segment import Segment
from .model import (
    Actuator,
    Module,
    _check_positive_finite,
    _module_tip,
    pa_to_psi,
    psi_to_pa,
    relaxation_force,
)

# --- CSV ----------------------------------------------------------------------------------------

FILES = {
    "blocked_force": ("pressure_psi", "force_N"),
    "free_extension": ("pressure_psi", "extension_m"),
    "relaxation": ("time_s", "force_N"),
    "module_tip": ("p1_psi", "p2_psi", "x_m", "z_m", "theta_rad"),
    "module_geometry": ("d_m",),
}


def read_csv(path, columns, *, min_rows: int = 3) -> dict[str, np.ndarray]:
    """Read the named numeric columns of a CSV file with a header line.

    Raises ValueError naming the file (and line, where there is one) for a missing file or
    column, a short row, a non-numeric or non-finite value, fewer than ``min_rows`` data rows,
    or a negative pressure (a column whose name ends in ``_psi`` or ``_pa``, or starts with
    ``pressure``).
    """
    path = Path(path)
    text = read_text(path, "CSV file")
    rows = [
        (i, row)
        for i, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1)
        if row and any(f.strip() for f in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header with {', '.join(columns)})")
    head_line, header = rows[0]
    header = [h.strip() for h in header]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(
            f"{path}:{head_line}: missing column(s) {', '.join(missing)}; "
            f"header has {', '.join(header)}"
        )
    idx = {c: header.index(c) for c in columns}
    out = {c: [] for c in columns}
    for line, row in rows[1:]:
        if len(row) < len(header):
            raise ValueError(f"{path}:{line}: expected {len(header)} fields, got {len(row)}")
        for c in columns:
            text = row[idx[c]].strip()
            try:
                v = float(text)
            except ValueError:
                raise ValueError(f"{path}:{line}: column {c}: {text!r} is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"{path}:{line}: column {c}: {text!r} is not finite")
            low = c.lower()
            if (low.endswith(("_psi", "_pa")) or low.startswith("pressure")) and v < 0:
                raise ValueError(f"{path}:{line}: column {c}: negative pressure {v}")
            out[c].append(v)
    n = len(rows) - 1
    if n < min_rows:
        raise ValueError(f"{path}: {n} data row(s), need at least {min_rows}")
    return {c: np.asarray(v, dtype=float) for c, v in out.items()}


# --- fitting ------------------------------------------------------------------------------------


@dataclasses.dataclass
class Fit:
    """One least-squares fit: values, 1-sigma uncertainties, covariance and residuals."""

    names: tuple[str, ...]
    values: np.ndarray
    sigmas: np.ndarray
    cov: np.ndarray
    residuals: np.ndarray
    rms: float

    def __getitem__(self, name):
        i = self.names.index(name)
        return float(self.values[i]), float(self.sigmas[i])


def _covariance(jac, r, w=None):
    jac = np.asarray(jac)
    r = np.asarray(r)
    w = np.ones_like(r) if w is None else np.asarray(w)
    n, p = jac.shape
    jw = jac * w[:, None]
    s2 = float(np.sum(w * w * r * r)) / max(n - p, 1)
    cov = s2 * np.linalg.inv(jw.T @ jw)
    return cov


def _linear_through_origin(xv, yv):
    """Fit y = b x; returns (b, sigma_b, residuals)."""
    b = float(np.dot(xv, yv) / np.dot(xv, xv))
    r = yv - b * xv
    cov = _covariance(xv[:, None], r)
    return b, float(np.sqrt(cov[0, 0])), r


def fit_blocked_force(pressure_pa, force_n) -> Fit:
    """A [m^2] from F = P A."""
    p, f = np.asarray(pressure_pa, float), np.asarray(force_n, float)
    a, sa, r = _linear_through_origin(p, f)
    return Fit(("area",), np.array([a]), np.array([sa]), np.array([[sa**2]]), r, _rms(r))


def fit_free_extension(pressure_pa, extension_m, area, area_sigma=0.0) -> Fit:
    """k [N/m] from z = P A / k; the uncertainty of A is propagated."""
    p, z = np.asarray(pressure_pa, float), np.asarray(extension_m, float)
    s, ss, r = _linear_through_origin(p, z)  # s = A / k
    k = area / s
    sk = abs(k) * math.hypot(ss / s, area_sigma / area)
    return Fit(("k",), np.array([k]), np.array([sk]), np.array([[sk**2]]), r, _rms(r))


def _rms(r):
    r = np.asarray(r)
    return float(np.sqrt(np.mean(r * r)))


def _lm(residual, x0, maxiter=200):
    """Levenberg–Marquardt in parameters scaled by |x0| (so all unknowns are O(1))."""
    from ..solver.lm import minimize_least_squares

    x0 = np.asarray(x0, float)
    scale = jnp.asarray(np.where(x0 != 0, np.abs(x0), 1.0))

    def scaled(u):
        return residual(u * scale)

    u, _, _, _ = minimize_least_squares(
        lambda u: scaled(u), jnp.asarray(x0) / scale, (), maxiter=maxiter, tol=1e-12, active=True
    )
    return np.asarray(u * scale)


def fit_relaxation(t_s, force_n) -> Fit:
    """F0, F_inf [N] and tau [s] from F(t) = F_inf + (F0 - F_inf) e^{-t/tau}."""
    t, f = np.asarray(t_s, float), np.asarray(force_n, float)
    tail = max(3, len(t) // 10)
    f_inf0 = float(np.mean(f[-tail:]))
    f00 = float(f[np.argmin(t)])
    amp = f - f_inf0
    sel = np.abs(amp) > 0.2 * abs(f00 - f_inf0)
    if np.count_nonzero(sel) >= 2 and abs(f00 - f_inf0) > 0:
        slope = np.polyfit(t[sel], np.log(np.abs(amp[sel])), 1)[0]
        tau0 = -1.0 / slope if slope < 0 else (t.max() - t.min()) / 5
    else:
        tau0 = (t.max() - t.min()) / 5
    tj, fj = jnp.asarray(t), jnp.asarray(f)

    def residual(x):
        return relaxation_force(tj, x[0], x[1], x[2]) - fj

    x = _lm(residual, [f00, f_inf0, tau0])
    r = np.asarray(residual(jnp.asarray(x)))
    cov = _covariance(jax.jacfwd(residual)(jnp.asarray(x)), r)
    return Fit(("F0", "F_inf", "tau"), x, np.sqrt(np.diag(cov)), cov, r, _rms(r))


def fit_module_tip(p1_pa, p2_pa, x_m, z_m, theta_rad, area, d, L0_guess=None) -> Fit:
    """EI [N m^2], k_axial [N/m] and L0 [m] from no-load tip poses (A and d taken as exact).

    Residuals are (x, z, theta) stacked; each group is weighted by its own residual scatter
    from a first pass. Returned ``residuals`` are unweighted, shape (n, 3).
    """
    p1, p2 = np.asarray(p1_pa, float), np.asarray(p2_pa, float)
    x, z, th = (np.asarray(v, float) for v in (x_m, z_m, theta_rad))
    # Initial guess: arc length from the chord, then two linear fits.
    half = 0.5 * th
    L_i = np.hypot(x, z) / np.where(np.abs(half) > 1e-9, np.sinc(half / np.pi), 1.0)
    n_sum, n_diff = area * (p1 + p2), area * (p2 - p1)
    slope, L0_0 = np.polyfit(n_sum, L_i, 1)
    if L0_guess is not None:
        L0_0 = L0_guess
    k0 = 1.0 / slope if slope > 0 else 1.0 / max(abs(slope), 1e-12)
    g = np.dot(d * n_diff * L_i, th) / np.dot(d * n_diff * L_i, d * n_diff * L_i)  # 1/EI
    EI0 = 1.0 / g
    jp1, jp2 = jnp.asarray(p1), jnp.asarray(p2)
    data = jnp.concatenate([jnp.asarray(x), jnp.asarray(z), jnp.asarray(th)])

    def model(q):
        xm, zm, tm = _module_tip(jp1, jp2, area, q[0], q[1], q[2], d)
        return jnp.concatenate([xm, zm, tm])

    n = len(p1)
    w = np.ones(3 * n)
    q = np.array([EI0, k0, L0_0])
    for _ in range(2):
        wj = jnp.asarray(w)
        q = _lm(lambda q, wj=wj: (model(q) - data) * wj, q)
        r = np.asarray(model(jnp.asarray(q)) - data)
        groups = r.reshape(3, n)
        sig = np.sqrt(np.mean(groups**2, axis=1))
        sig = np.where(sig > 0, sig, 1.0)
        w = np.repeat(1.0 / sig, n)
    r = np.asarray(model(jnp.asarray(q)) - data)
    cov = _covariance(jax.jacfwd(model)(jnp.asarray(q)), r, w)
    res = r.reshape(3, n).T
    return Fit(("EI", "k_axial", "L0"), q, np.sqrt(np.diag(cov)), cov, res, _rms(r))


# --- calibration --------------------------------------------------------------------------------

UNITS = {
    "area": "m^2",
    "k": "N/m",
    "tau": "s",
    "c": "N s/m",
    "F0": "N",
    "F_inf": "N",
    "EI": "N m^2",
    "k_axial": "N/m",
    "L0": "m",
    "d": "m",
}


@dataclasses.dataclass
class CalibrationResult:
    """Fitted parameters ``{name: (value, sigma)}`` (SI units, see ``UNITS``), residual RMS per
    test, and the data (SI) for plotting."""

    params: dict[str, tuple[float, float]]
    rms: dict[str, float]
    data: dict[str, dict[str, list[float]]] = dataclasses.field(default_factory=dict)
    notes: str = "c = k * tau (relaxation time taken as the piston's c/k); d measured, exact"

    def value(self, name) -> float:
        return self.params[name][0]

    def sigma(self, name) -> float:
        return self.params[name][1]

    def actuator(self) -> Actuator:
        return Actuator(self.value("area"), self.value("k"), self.value("c"))

    def segment(self, **kw) -> Segment:
        return Segment(
            EI=self.value("EI"),
            k_axial=self.value("k_axial"),
            L0=self.value("L0"),
            d=self.value("d"),
            **kw,
        )

    def module(self, **kw) -> Module:
        return Module(self.segment(**kw), self.actuator())

    def summary(self) -> str:
        lines = ["parameter        value          1-sigma        unit"]
        for name, (v, s) in self.params.items():
            lines.append(f"{name:<10} {v:>14.6g} {s:>14.3g}    {UNITS.get(name, '')}")
        lines.append("residual rms: " + ", ".join(f"{k} {v:.3g}" for k, v in self.rms.items()))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "params": {
                k: {"value": v, "sigma": s, "unit": UNITS.get(k, "")}
                for k, (v, s) in self.params.items()
            },
            "rms": self.rms,
            "notes": self.notes,
            "data": self.data,
        }

    @classmethod
    def from_dict(cls, d: dict) -> CalibrationResult:
        params = {k: (float(v["value"]), float(v["sigma"])) for k, v in d["params"].items()}
        return cls(params, dict(d.get("rms", {})), d.get("data", {}), d.get("notes", ""))


def _load_dir(data_dir):
    data_dir = Path(data_dir)
    out = {}
    for name, cols in FILES.items():
        out[name] = read_csv(
            data_dir / f"{name}.csv", cols, min_rows=1 if name == "module_geometry" else 3
        )
    return out


def calibrate(data_dir) -> CalibrationResult:
    """Fit A, k, tau, c, EI, k_axial and L0 from the CSV files in ``data_dir``.

    The files are described in :mod:`smoothcurve.actuators`.
    """
    raw = _load_dir(data_dir)
    bf, fe, rx, mt = (
        raw[k] for k in ("blocked_force", "free_extension", "relaxation", "module_tip")
    )
    d = float(raw["module_geometry"]["d_m"][0])
    _check_positive_finite(f"{Path(data_dir) / 'module_geometry.csv'}: d_m", d)
    p_bf = psi_to_pa(bf["pressure_psi"])
    p_fe = psi_to_pa(fe["pressure_psi"])
    p1, p2 = psi_to_pa(mt["p1_psi"]), psi_to_pa(mt["p2_psi"])

    fa = fit_blocked_force(p_bf, bf["force_N"])
    area, s_area = fa["area"]
    fk = fit_free_extension(p_fe, fe["extension_m"], area, s_area)
    k, s_k = fk["k"]
    fr = fit_relaxation(rx["time_s"], rx["force_N"])
    tau, s_tau = fr["tau"]
    c = k * tau
    s_c = abs(c) * math.hypot(s_k / k, s_tau / tau)
    fm = fit_module_tip(p1, p2, mt["x_m"], mt["z_m"], mt["theta_rad"], area, d)

    def with_area(fitted):
        # the module data fix only A/EI and A/k_axial (theta = d A dP L / EI, L - L0 =
        # A sum P / k_axial), so EI and k_axial carry the area's relative uncertainty too
        value, sigma = fitted
        return value, math.hypot(sigma, abs(value) * s_area / area)

    params = {
        "area": (area, s_area),
        "k": (k, s_k),
        "tau": (tau, s_tau),
        "c": (c, s_c),
        "F0": fr["F0"],
        "F_inf": fr["F_inf"],
        "EI": with_area(fm["EI"]),
        "k_axial": with_area(fm["k_axial"]),
        "L0": fm["L0"],
        "d": (d, 0.0),
    }
    rms = {
        "blocked_force_N": fa.rms,
        "free_extension_m": fk.rms,
        "relaxation_N": fr.rms,
        "module_x_m": _rms(fm.residuals[:, 0]),
        "module_z_m": _rms(fm.residuals[:, 1]),
        "module_theta_rad": _rms(fm.residuals[:, 2]),
    }
    data = {
        "blocked_force": {"pressure_pa": p_bf.tolist(), "force_N": bf["force_N"].tolist()},
        "free_extension": {"pressure_pa": p_fe.tolist(), "extension_m": fe["extension_m"].tolist()},
        "relaxation": {"time_s": rx["time_s"].tolist(), "force_N": rx["force_N"].tolist()},
        "module_tip": {
            "p1_pa": p1.tolist(),
            "p2_pa": p2.tolist(),
            "x_m": mt["x_m"].tolist(),
            "z_m": mt["z_m"].tolist(),
            "theta_rad": mt["theta_rad"].tolist(),
        },
    }
    return CalibrationResult(params, rms, data)


def save_calibration(result: CalibrationResult, path) -> None:
    """Write a calibration as JSON (parameters with sigma and unit, residual RMS, data),
    atomically: the file is complete or absent."""
    write_text(path, json.dumps(result.to_dict(), indent=2))


def load_calibration(path) -> CalibrationResult:
    """Read a calibration written by :func:`save_calibration`; errors name the file."""
    text = read_text(path, "calibration file")
    try:
        result = CalibrationResult.from_dict(json.loads(text))
    except json.JSONDecodeError as err:
        raise FileError(f"{path}: not valid JSON (line {err.lineno}: {err.msg})") from None
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise FileError(
            f"{path}: not a calibration written by smoothcurve calibrate ({type(err).__name__}: "
            f"{err})"
        ) from None
    for name in ("area", "EI", "k_axial", "L0", "d"):
        if name not in result.params:
            raise FileError(f"{path}: the calibration has no parameter {name!r}")
        _check_positive_finite(f"{path}: {name}", result.value(name))
    return result


def plot_calibration(result: CalibrationResult, path=None):
    """Data vs fit for the four tests (cf. the report's Figs. 5–6); saves to ``path`` if given."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    v = result.value
    dat = result.data
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    ax = axes[0, 0]
    p = pa_to_psi(np.asarray(dat["blocked_force"]["pressure_pa"]))
    ax.plot(p, dat["blocked_force"]["force_N"], "o", ms=4, label="data")
    pp = np.linspace(0, p.max(), 50)
    ax.plot(pp, psi_to_pa(pp) * v("area"), "-", label=f"fit A = {v('area'):.4g} m$^2$")
    ax.set(xlabel="pressure [psi]", ylabel="blocked force [N]", title="Blocked force")
    ax.legend()
    ax = axes[0, 1]
    p = pa_to_psi(np.asarray(dat["free_extension"]["pressure_pa"]))
    ax.plot(p, 1e3 * np.asarray(dat["free_extension"]["extension_m"]), "o", ms=4, label="data")
    pp = np.linspace(0, p.max(), 50)
    ax.plot(pp, 1e3 * psi_to_pa(pp) * v("area") / v("k"), "-", label=f"fit k = {v('k'):.4g} N/m")
    ax.set(xlabel="pressure [psi]", ylabel="free extension [mm]", title="Free extension")
    ax.legend()
    ax = axes[1, 0]
    t = np.asarray(dat["relaxation"]["time_s"])
    ax.plot(t, dat["relaxation"]["force_N"], "o", ms=3, label="data")
    tt = np.linspace(t.min(), t.max(), 200)
    ax.plot(
        tt,
        relaxation_force(tt, v("F0"), v("F_inf"), v("tau")),
        "-",
        label=f"fit tau = {v('tau'):.3g} s",
    )
    ax.set(xlabel="time [s]", ylabel="force [N]", title="Relaxation after a step extension")
    ax.legend()
    ax = axes[1, 1]
    mt = dat["module_tip"]
    p1, p2 = np.asarray(mt["p1_pa"]), np.asarray(mt["p2_pa"])
    fit = np.asarray(result.module(n_modes=1).tip_pose_from_pressures(p1, p2))
    ax.plot(1e3 * np.asarray(mt["z_m"]), 1e3 * np.asarray(mt["x_m"]), "o", ms=4, label="data")
    ax.plot(1e3 * fit[:, 1], 1e3 * fit[:, 0], "x", ms=5, label="fit")
    ax.set(
        xlabel="tip lateral z [mm]",
        ylabel="tip axial x [mm]",
        title=f"Module tip (EI = {v('EI'):.3g} N m$^2$, k_ax = {v('k_axial'):.3g} N/m)",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=120)
        plt.close(fig)
    return fig

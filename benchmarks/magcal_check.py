"""`studio magcal --check` on real recordings: the heading error of right and wrong calibrations.

Run:  PYTHONPATH=. python benchmarks/magcal_check.py [--directions 8]

For each excerpt in tests/data (BROAD trial 21, a full sweep; the tyrex Nexus 5 walk; see tests/data/README.md):
the studio's own calibration of the file (`studio magcal`'s), the plain 4/7/10-element least-squares fits of
every reading, and the studio's calibration with V moved by 3 and 5 µT in `--directions` random directions or
invW rotated by 5° and 10° about each board axis. Printed: heading error ± uncertainty (95th percentiles, °),
whether the readings could judge it, and whether it fits. These are the figures in docs/magnetic-calibration.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from studio.calibration.check import SWEEP_CHECK_PARAMS, check_calibration
from studio.calibration.magnetic import MagCalibration, MagFit, fit_robust
from studio.calibration.offline import calibrate_samples, file_calibration
from studio.sample_input import load_samples_needing

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"


def _moved(cal: MagCalibration, dv=(0.0, 0.0, 0.0), rot: np.ndarray | None = None) -> MagCalibration:
    w = np.array(cal.soft_iron_inv) if rot is None else rot @ np.array(cal.soft_iron_inv)
    return MagCalibration(cal.model, tuple(np.array(cal.hard_iron_ut) + dv), tuple(map(tuple, w)), cal.field_ut,
                          cal.fit_error_pct)


def _line(label: str, cal: MagCalibration, mag, accel) -> str:
    c = check_calibration(cal, mag, accel, SWEEP_CHECK_PARAMS)
    verdict = "fits" if c.fits else "does not fit" if c.can_judge else "cannot judge"
    return (f"  {label:<28} {c.heading_error_deg:6.1f}° ± {c.heading_uncertainty_deg:.1f}°  {verdict}"
            f"  (gaps {c.gaps_pct:.0f} %)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--directions", type=int, default=8, help="random directions per hard-iron error")
    args = ap.parse_args()
    rng = np.random.default_rng(5)
    for name in ("broad21_sweep.csv", "tyrex_jakob_ar_mag.csv"):
        path = DATA / name
        samples = load_samples_needing(str(path), ("mag_ut",))
        own = file_calibration(calibrate_samples(samples), samples)
        x = np.loadtxt(path, delimiter=",", skiprows=1)
        mag, accel = x[:, 4:7], x[:, 1:4]
        print(f"{name}: {len(mag)} readings, the studio's {own.model}-element calibration, dip {own.inclination_deg:.1f}°")
        print(_line("studio's own", own, mag, accel))
        for model in (4, 7, 10):
            fit, _ = fit_robust(mag, model)
            if isinstance(fit, MagFit):
                best = MagCalibration(model, fit.hard_iron_ut, fit.soft_iron_inv, fit.field_ut, fit.fit_error_pct)
                print(_line(f"{model}-element fit of all", best, mag, accel))
        for d in (3.0, 5.0):
            for _ in range(args.directions):
                u = rng.normal(size=3)
                print(_line(f"V + {d:g} µT", _moved(own, d * u / np.linalg.norm(u)), mag, accel))
        for deg in (5.0, 10.0):
            for axis in "xyz":
                rot = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
                print(_line(f"invW rotated {deg:g}° about {axis}", _moved(own, rot=rot), mag, accel))


if __name__ == "__main__":
    main()

"""Mounting alignment between two simulated boards on one rig: recovered rotation error, over mounts and seeds.

    python benchmarks/board_compare.py [--seconds 30] [--seeds 5]

Each trial tumbles a rig carrying board A (rig axes) and board B (turned by a random mount, its own
noise, gyro bias and accelerometer offset), then runs `studio.compare.estimate_mounting` on their
gyro and accelerometer streams paired by time. Prints the median and worst angle between the
estimated and the true mount (goal: < 0.5°).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from studio.rotations import quat_angle_between_deg  # noqa: E402
from studio.compare import estimate_mounting  # noqa: E402
from studio.simulator import BoardParams, SensorModelParams, SimBoard  # noqa: E402
from studio.transports.sim import mount_quat  # noqa: E402


def trial(seed: int, seconds: float) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    ypr = (rng.uniform(-180, 180), rng.uniform(-85, 85), rng.uniform(-180, 180))
    mount = mount_quat(*ypr)
    a = SimBoard(BoardParams(seed=seed, jitter_us=100.0))
    b = SimBoard(BoardParams(seed=seed, jitter_us=100.0, mount_wxyz=mount, noise_seed=seed + 1000,
                             sensors=SensorModelParams(gyro_bias_dps=tuple(rng.uniform(-3, 3, 3)),
                                                       accel_offset_g=tuple(rng.uniform(-0.04, 0.04, 3)))))
    n = a.duration_samples(seconds)
    ra, rb = a.readings(n), b.readings(n)

    def arrays(rs):
        return (np.array([r.t_us for r in rs]) * 1e-6, np.array([r.gyro_dps for r in rs]),
                np.array([r.accel_g for r in rs]))

    t0 = time.perf_counter()
    est = estimate_mounting(*arrays(ra), *arrays(rb))
    return quat_angle_between_deg(est.quat_wxyz, mount), time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    results = [trial(seed, args.seconds) for seed in range(args.seeds)]
    errors = np.array([r[0] for r in results])
    print(f"mounting error over {args.seeds} random mounts, {args.seconds:.0f} s each: "
          f"median {np.median(errors):.3f}°, worst {errors.max():.3f}° (goal < 0.5°); "
          f"solve time median {np.median([r[1] for r in results]) * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())

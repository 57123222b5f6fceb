"""Board-evaluation figures: noise and Allan recovery on the simulator, timing exactness, and a real recording.

    python benchmarks/noise.py [PATH/TO/xio_fusion/sensor_data.csv]

Prints, side by side with the truth:
1. noise density, ARW, rate random walk and bias instability recovered from a still simulated board
   (SimBoard stepped for 5 min; the same sensor model vectorised for a 30 min bias-walk run);
2. timing figures on a synthetic stream with injected drops, a reordered sample, jitter and host latency;
3. the measured rate, jitter and gaps of the x-io Fusion example recording (and its noise on the still
   stretch it starts with);
4. how long the analysis takes (median of 3 runs);
5. noise density against the ARW of the same run (N = D/√2) on BROAD's resting gyros (real), the white band
   against the old fixed 10–80 % of Nyquist, and the verdicts of a simulated part built at its datasheet values.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from studio.analysis.allan import FLICKER_FLOOR, allan_deviation, allan_figures  # noqa: E402
from studio.analysis.noise import sensor_noise  # noqa: E402
from studio.analysis.session import SessionArrays, evaluate  # noqa: E402
from studio.analysis.span import evaluate_still_span  # noqa: E402
from studio.analysis.timing import timing_health  # noqa: E402
from studio.samples import Sample  # noqa: E402
from studio.simulator import BoardParams, SensorModelParams, SimBoard  # noqa: E402

DEFAULT_XIO = ROOT.parent / "shared" / "data" / "xio_fusion" / "sensor_data.csv"


def row(name: str, truth: float, got: float | None, unit: str) -> None:
    if got is None:
        print(f"  {name:<34} truth {truth:>10.4g} {unit:<10} got        –")
        return
    print(f"  {name:<34} truth {truth:>10.4g} {unit:<10} got {got:>10.4g}   error {100 * (got / truth - 1):+6.2f} %")


def simulator_densities() -> None:
    truth = SensorModelParams(accel_noise_ug_rthz=126.0, gyro_noise_mdps_rthz=25.0, mag_noise_nt_rthz=100.0)
    board = SimBoard(BoardParams(profile="still", seed=7, rate_hz=100.0, sensors=truth))
    t0 = time.perf_counter()
    samples = [Sample(t_s=r.t_us * 1e-6, seq=r.seq, accel_g=r.accel_g, gyro_dps=r.gyro_dps, mag_ut=r.mag_ut)
               for r in board.readings(30_000)]
    gen_s = time.perf_counter() - t0
    out = evaluate(SessionArrays.from_samples(samples)).to_json()
    print(f"1a. SimBoard, still, 100 Hz, 5 min (stepped in {gen_s:.1f} s); worst axis of three")

    def worst(values: list[float], t: float) -> float:
        return max(values, key=lambda v: abs(v / t - 1))

    row("accel noise density", 126.0, worst(out["accel"]["noise_density_ug_rthz"], 126.0), "µg/√Hz")
    row("gyro noise density", 25.0, worst(out["gyro"]["noise_density_mdps_rthz"], 25.0), "mdps/√Hz")
    row("mag noise density", 100.0, worst(out["mag"]["noise_density_nt_rthz"], 100.0), "nT/√Hz")
    arw = 60 * 25e-3 / math.sqrt(2)
    row("gyro ARW (σ of −1/2 line at 1 s)", arw, worst(out["gyro"]["arw_deg_rthr"], arw), "°/√h")
    row("gyro std", 25e-3 * math.sqrt(50), worst(out["gyro"]["std_dps"], 25e-3 * math.sqrt(50)), "°/s")


def vectorised_bias_walk(seconds: float = 1800.0, rate_hz: float = 100.0, density: float = 0.025,
                         walk: float = 0.02, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    white = rng.normal(0, density * math.sqrt(rate_hz / 2), (n, 3))
    return white + np.cumsum(rng.normal(0, walk / math.sqrt(rate_hz), (n, 3)), axis=0)


def simulator_allan() -> None:
    fs, d, k = 100.0, 0.025, 0.02
    y = vectorised_bias_walk(density=d, walk=k)
    t = np.arange(len(y)) / fs
    gyro = sensor_noise("gyro", t, y).to_json()
    n_true = d / math.sqrt(2)
    print("1b. simulator gyro model, vectorised: 30 min at 100 Hz, 25 mdps/√Hz + bias walk 0.02 °/s/√s")
    for i, axis in enumerate("xyz"):
        row(f"{axis}: ARW", 60 * n_true, gyro["arw_deg_rthr"][i], "°/√h")
        row(f"{axis}: rate random walk", k * 3600 * 60, gyro["rrw_dph_rthr"][i], "°/h/√h")
        sigma_min = math.sqrt(2 * n_true * k / math.sqrt(3))
        row(f"{axis}: bias instability (min/0.664)", sigma_min / FLICKER_FLOOR * 3600,
            gyro["bias_instability_dph"][i], "°/h")


def timing_exactness() -> None:
    rng = np.random.default_rng(0)
    n, fs, jitter = 60_000, 100.0, 50e-6
    t = np.arange(n) / fs + rng.normal(0, jitter, n)
    keep = np.ones(n, bool)
    keep[[1000, 20_000, 20_001, 20_002]] = False
    keep[40_000:40_025] = False
    t, seq = t[keep], np.arange(n)[keep] % 256
    t[[300, 301]] = t[[301, 300]]
    seq[[300, 301]] = seq[[301, 300]]
    host = 10.0 + t / (1 + 25e-6)
    chunk_end = np.minimum((np.arange(len(t)) // 8) * 8 + 7, len(t) - 1)
    stalls = (rng.random(len(t)) < 0.02) * rng.uniform(0, 0.08, len(t))
    busy = np.where(t > 0.85 * t.max(), 0.015, 0.0)  # the host was busy for the last 1.5 min
    host = host[chunk_end] + (rng.uniform(1e-3, 3e-3, len(t)) + stalls + busy)[chunk_end]
    h = timing_health(t, seq, host)
    print("2. synthetic 100 Hz stream, 10 min: drops of 1, 3, 25 samples; one swap; 50 µs jitter;")
    print("   8-sample chunks, 1–3 ms latency, 2 % stalls up to 80 ms, +15 ms while the host is busy in the")
    print("   last 15 %; board clock 25 ppm fast")
    print(f"  gaps {h.gaps} (truth 3)   missing {h.missing_samples} (truth 29)   dropped seq {h.dropped_seq} "
          f"(truth 29, uint8 wrap)   out of order {h.out_of_order} (truth 1)")
    print(f"  rate {h.rate_hz:.6f} Hz (truth 100)   jitter {h.period_std_s * 1e6:.2f} µs "
          f"(truth √2·50 = {math.sqrt(2) * 50:.2f})   drift {h.drift_ppm:+.2f} ppm (truth +25)")
    slope = np.polyfit(t, host - t, 1)[0]
    print(f"  plain least-squares drift over every sample, for reference: {(1 / (1 + slope) - 1) * 1e6:+.2f} ppm")


def load_xio(path: Path) -> list[Sample]:
    """x-io Fusion example CSV: time (s), gyroscope xyz (°/s), accelerometer xyz (g), magnetometer xyz (µT)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return [Sample(t_s=float(r[0]), gyro_dps=tuple(r[1:4]), accel_g=tuple(r[4:7]), mag_ut=tuple(r[7:10]))
            for r in data]


def still_stretch(gyro_dps: np.ndarray, threshold_dps: float = 1.5) -> slice:
    """The longest run of samples whose gyro magnitude stays within `threshold_dps` of the recording's median
    (a plain reference rule beside the studio's still-span detection)."""
    mag = np.linalg.norm(gyro_dps - np.median(gyro_dps, axis=0), axis=1)
    calm = mag < threshold_dps
    best, start = (0, 0), None
    for i, c in enumerate(np.append(calm, False)):
        if c and start is None:
            start = i
        elif not c and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return slice(*best)


def xio(path: Path) -> None:
    samples = load_xio(path)
    arrays = SessionArrays.from_samples(samples)
    h = timing_health(arrays.t_s)
    print(f"3. x-io Fusion sensor_data.csv: {len(samples)} samples over {h.duration_s:.1f} s")
    print(f"  measured rate {h.rate_hz:.3f} Hz (nominal, median period: {h.nominal_rate_hz:.3f} Hz)")
    print(f"  jitter: period std {h.period_std_s * 1e6:.1f} µs, min {h.period_min_s * 1e3:.3f} ms, "
          f"max {h.period_max_s * 1e3:.3f} ms; gaps {h.gaps} ({h.missing_samples} samples); "
          f"out of order {h.out_of_order}; duplicates {h.duplicate_timestamps}")
    d = np.diff(np.sort(arrays.t_s))
    print(f"  reference (plain numpy on the raw periods): std {np.std(d) * 1e6:.1f} µs, "
          f"max {d.max() * 1e3:.3f} ms, 1/mean {1 / d.mean():.3f} Hz")
    hist = h.histogram
    top = np.argsort(hist.counts)[::-1][:3]
    print("  most common periods: " + ", ".join(
        f"{(hist.edges_s[i] + hist.edges_s[i + 1]) * 500:.3f} ms ×{hist.counts[i]}" for i in top)
        + f"; {hist.below} shorter and {hist.above} longer than the histogram")
    s = still_stretch(arrays.gyro_dps)
    found = evaluate_still_span(arrays)
    if found.evaluation is None:
        print(f"  still span: none ({found.error})")
        return
    out = found.evaluation.to_json()
    print(f"  still span found {found.span_s[0]:.1f}–{found.span_s[1]:.1f} s ({len(found.arrays)} samples; "
          f"the reference rule, |gyro − median| < 1.5 °/s, gives {arrays.t_s[s.start]:.1f}–"
          f"{arrays.t_s[s.stop - 1]:.1f} s): noise density "
          f"accel {fmt3(out['accel']['noise_density_ug_rthz'])} µg/√Hz, "
          f"gyro {fmt3(out['gyro']['noise_density_mdps_rthz'])} mdps/√Hz, "
          f"mag {fmt3(out['mag']['noise_density_nt_rthz'])} nT/√Hz; "
          f"gyro ARW {fmt3(out['gyro']['arw_deg_rthr'])} °/√h")


def fmt3(values: list[float | None]) -> str:
    return "/".join("–" if v is None else f"{v:.3g}" for v in values)


def speed() -> None:
    fs = 100.0
    y = vectorised_bias_walk()
    n = len(y)
    t = np.arange(n) / fs
    arrays = SessionArrays(t, np.arange(n, dtype=float), t + 1.0, y * 0 + [0, 0, 1], y, y * 0 + 30.0,
                           np.full(n, np.nan), np.full(n, np.nan))
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        evaluate(arrays)
        runs.append(time.perf_counter() - t0)
    adev_runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        allan_figures(*allan_deviation(y[:, 0], fs))
        adev_runs.append(time.perf_counter() - t0)
    print(f"4. speed: evaluate() of 30 min at 100 Hz (180 k samples, 3 sensors): "
          f"median {statistics.median(runs):.2f} s; "
          f"one axis's Allan curve + figures: {statistics.median(adev_runs) * 1e3:.0f} ms")


def density_against_arw(broad: Path = ROOT.parent / "shared" / "data" / "broad") -> None:
    import scipy.io

    from studio.analysis.datasheets import part_figures
    from studio.analysis.noise import density_from_psd

    rests = (("01_undisturbed_slow_rotation_A", 1, 30), ("03_undisturbed_slow_rotation_C", 1, 44),
             ("10_undisturbed_slow_translation_A", 1, 34), ("21_undisturbed_fast_combined", 1, 34))
    print("5. gyro noise density / (√2·ARW), x/y/z, on BROAD's first rest: white band | 10–80 % of Nyquist")
    for name, a, b in rests:
        path = broad / f"{name}.mat"
        if not path.exists():
            print(f"  skipped: {path} not found")
            return
        trial = scipy.io.loadmat(path)
        fs = float(np.ravel(trial["sampling_rate"])[0])
        gyro = np.degrees(trial["imu_gyr"][int(a * fs):int(b * fs)])
        noise = sensor_noise("gyro", np.arange(len(gyro)) / fs, gyro)
        out = noise.to_json()
        implied = np.array(out["arw_deg_rthr"]) / 60.0 * math.sqrt(2.0) * 1e3
        fixed = np.array([density_from_psd(x.psd_freqs_hz, x.psd, fs) for x in noise.axes]) * 1e3
        band = out["density_band_hz"]
        print(f"  {name[:2]} ({b - a} s, band {band[0]:.2f}–{band[1]:.0f} Hz): "
              f"{fmt3(list(np.array(out['noise_density_mdps_rthz']) / implied))} | {fmt3(list(fixed / implied))}")
    figures, _, _ = part_figures(["fxos8700", "fxas21002"])
    tally: dict[str, int] = {}
    plain = 0
    for seed in range(1, 11):
        board = SimBoard(BoardParams(profile="still", seed=seed, sensors=SensorModelParams(gyro_bias_dps=(3.0, -3.0, 3.0))))
        r = board.readings(board.duration_samples(30.0))
        nan = np.full(len(r), np.nan)
        col = lambda k: np.array([getattr(x, k) for x in r], dtype=float)  # noqa: E731
        ev = evaluate(SessionArrays(col("t_s"), nan, nan, col("accel_g"), col("gyro_dps"), col("mag_ut"), nan, nan),
                      figures)
        for c in ev.checks:
            tally[c.verdict] = tally.get(c.verdict, 0) + 1
            plain += c.passed is False
    print(f"  a part at its datasheet values, 10 × 30 s, 4 checks: verdicts {tally}; "
          f"the value alone against the limit fails {plain} of 40")


def main(argv: list[str]) -> int:
    path = Path(argv[1]) if len(argv) > 1 else DEFAULT_XIO
    simulator_densities()
    simulator_allan()
    timing_exactness()
    if path.exists():
        xio(path)
    else:
        print(f"3. skipped: {path} not found (give the x-io sensor_data.csv path)")
    speed()
    density_against_arw()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

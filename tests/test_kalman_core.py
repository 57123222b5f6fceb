"""One Kalman core: the error-state filter against filterpy step by step, batch equal to live, singular
steps counted (never NaN), the garbage collector left running, and no private names across modules."""

from __future__ import annotations

import ast
import gc
import math
from collections import Counter
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from numpy.linalg import LinAlgError

from studio.fusion import KalmanParams, make_estimator
from studio.fusion.error_state import ErrorStateFilter, spd_inverse
from studio.fusion.estimator import Estimator
from studio.samples import Sample
from tests.test_fusion_algorithms import _linear_burst, synth

FUSION = Path(__file__).resolve().parent.parent / "studio" / "fusion"


def varied_run(duration_s=40.0, seed=5):
    """A run whose fusion periods use every measurement set: rest offset, tilt and heading alone and combined."""
    d = synth(duration_s, seed=seed, rest_s=12.0)
    t = d["t"]
    d["acc"][(t > 3) & (t < 6)] *= 1.3  # a steady wrong |a| at rest: tilt rejected while the offset is read
    d["mag"][(t > 7) & (t < 10)] *= 1.6  # a magnet at rest: heading rejected
    _linear_burst(d, 20.0, 1.5, 0.5)  # a shove in motion: tilt rejected
    d["mag"][(t > 26) & (t < 29)] *= 1.6  # a magnet in motion
    return d


def close(ours, ref, rel=1e-12):
    """Equal to `rel` of the reference's largest entry (the covariances span many decades)."""
    ours, ref = np.asarray(ours, float), np.asarray(ref, float)
    assert ours.shape == ref.shape
    scale = max(np.abs(ref).max(), 1e-300)
    assert np.abs(ours - ref).max() <= rel * scale, np.abs(ours - ref).max() / scale


def filterpy_filter(x, P):
    kf = KalmanFilter(dim_x=6, dim_z=1)
    kf.x = np.array(x, float).reshape(6, 1)
    kf.P = np.array(P, float)
    return kf


# -------------------------------------------------------------- the filter against filterpy

def test_every_step_of_a_real_run_equals_filterpys_kalman_filter():
    """Each predict and update of a run, from the very x and P it started with, against filterpy's own
    KalmanFilter.predict(F=F, Q=Q) and update(z, R=diag(r), H=I[idx]), H's tilt rows with their lag
    coupling when the filter passes one (`kalman_lag`)."""
    d = varied_run()
    est = make_estimator("kalman9", "NED")
    kf = est.core.kf
    predict, update = kf.predict, kf.update
    steps = []

    def rec_predict(F, Q):
        before = (kf.x.copy(), kf.P.copy(), F.copy(), Q.copy())
        predict(F, Q)
        steps.append(("predict", before, (kf.x.copy(), kf.P.copy())))

    def rec_update(idx, z, r_var, gain_map=None, coupling=None):
        H = np.eye(6)[list(idx)]
        if coupling is not None:
            H[list(coupling[0])] += coupling[1]
        before = (kf.x.copy(), kf.P.copy(), idx, list(z), list(r_var), H)
        update(idx, z, r_var, gain_map, coupling)
        steps.append(("update", before, (kf.x.copy(), kf.P.copy())))

    kf.predict, kf.update = rec_predict, rec_update
    est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    sets = Counter(s[1][2] for s in steps if s[0] == "update")
    assert {len(idx) for idx in sets} == {1, 2, 3, 4, 5, 6}, sets  # closed forms and Cholesky all used
    assert sum(s[0] == "predict" for s in steps) > 1000
    for kind, before, (x, P) in steps:
        if kind == "predict":
            x0, P0, F, Q = before
            ref = filterpy_filter(x0, P0)
            ref.predict(F=F, Q=Q)
        else:
            x0, P0, idx, z, r_var, H = before
            ref = filterpy_filter(x0, P0)
            ref.update(np.array(z).reshape(-1, 1), R=np.diag(r_var), H=H)
        close(x, ref.x.ravel())
        close(P, ref.P)
    assert est.core.kf.singular_updates == 0


def test_a_nonzero_error_state_follows_filterpy_too():
    """Between feedbacks x is zero; the filter handles any x as filterpy does (random F, Q, P, x, z)."""
    rng = np.random.default_rng(11)
    for idx in [(2,), (0, 1), (0, 1, 2), (3, 4, 5, 2), (3, 4, 5, 0, 1), (3, 4, 5, 0, 1, 2), (5, 0)]:
        A = rng.normal(size=(6, 6))
        P0 = A @ A.T * 1e-4 + np.eye(6) * 1e-6
        F = np.eye(6) + rng.normal(size=(6, 6)) * 0.05
        Q = np.diag(rng.uniform(1e-9, 1e-7, 6))
        x0 = rng.normal(size=6) * 1e-3
        z = rng.normal(size=len(idx)).tolist()
        r_var = rng.uniform(1e-5, 1e-2, len(idx)).tolist()
        ours = ErrorStateFilter(6)
        ours.x, ours.P = x0.copy(), P0.copy()
        assert ours.step(F, Q, idx, z, r_var)
        ref = filterpy_filter(x0, P0)
        ref.predict(F=F, Q=Q)
        ref.update(np.array(z).reshape(-1, 1), R=np.diag(r_var), H=np.eye(6)[list(idx)])
        close(ours.x, ref.x.ravel())
        close(ours.P, ref.P)
        assert ours.take_error() == pytest.approx(ref.x.ravel().tolist(), rel=1e-12, abs=1e-300)
        assert ours.take_error() == [0.0] * 6  # fed back: zero again


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 6])
def test_the_innovation_inverse_equals_numpys_and_refuses_what_is_not_positive_definite(k):
    rng = np.random.default_rng(k)
    for _ in range(20):
        A = rng.normal(size=(k, k)) * 10.0 ** rng.uniform(-4, 0)
        S = A @ A.T + np.eye(k) * 10.0 ** rng.uniform(-8, -2)
        close(np.array(spd_inverse(S.tolist())).reshape(k, k), np.linalg.inv(S), rel=1e-9)
    S = np.eye(k)
    S[-1, -1] = -1.0  # indefinite
    for bad in (np.zeros((k, k)), S, np.full((k, k), np.nan), np.diag(np.full(k, np.inf))):
        with pytest.raises(LinAlgError):
            spd_inverse(bad.tolist())
    if k > 1:
        S = np.eye(k)
        S[0, 1] = S[1, 0] = 1.0  # singular, positive semi-definite
        with pytest.raises(LinAlgError):
            spd_inverse(S.tolist())


# -------------------------------------------------------------- singular steps: counted, never NaN

def test_singular_or_non_finite_steps_are_refused_counted_and_keep_the_previous_state():
    F, Q = np.eye(6), np.eye(6) * 1e-8
    P_good = np.diag([1e-4, 1e-4, 1e-3, 1e-6, 1e-6, 1e-6])
    # name: (changes, what is kept: the prediction when it was finite, else the state before the period)
    cases = {
        "S zero (P and R zero)": (dict(P=np.zeros((6, 6)), Q=np.zeros((6, 6)), r=[0.0, 0.0]), "prediction"),
        "NaN measurement": (dict(z=[math.nan, 0.2]), "prediction"),
        "infinite measurement": (dict(z=[math.inf, 0.2]), "prediction"),
        "NaN variance": (dict(r=[math.nan, 1e-3]), "prediction"),
        "NaN in Q": (dict(Q=np.diag([1e-8] * 5 + [math.nan])), "before"),
        "NaN in F": (dict(F=np.diag([1.0] * 5 + [math.nan])), "before"),
    }
    for name, (c, kept) in cases.items():
        kf = ErrorStateFilter(6)
        P0 = c.get("P", P_good)
        kf.reset(P0.copy())
        ok = kf.step(c.get("F", F), c.get("Q", Q), (0, 1), c.get("z", [0.1, 0.2]), c.get("r", [1e-3, 1e-3]))
        assert not ok and kf.singular_updates == 1, name
        assert np.isfinite(kf.P).all() and kf.take_error() == [0.0] * 6, name
        want = P0 if kept == "before" else P0 + c.get("Q", Q)
        assert np.array_equal(kf.P, want), name
    kf = ErrorStateFilter(6)
    kf.reset(P_good.copy())
    assert kf.step(F, Q, (0, 1), [0.1, 0.2], [1e-3, 1e-3]) and kf.singular_updates == 0  # the good case


def test_a_filter_with_zero_noise_counts_its_singular_updates_and_keeps_flying_on_the_gyro():
    zero = KalmanParams(gyro_noise_dps_rthz=0.0, gyro_offset_rw_dps_rts=0.0, accel_noise_g=0.0,
                        accel_inflation=0.0, mag_noise_deg=0.0, mag_inflation=0.0, rest_offset_noise_dps=0.0,
                        init_tilt_deg=0.0, init_heading_deg=0.0, init_offset_dps=0.0)
    d = synth(10.0, seed=3, rest_s=3.0)
    for batch in (True, False):
        est = make_estimator("kalman9", "NED", params=zero)  # P and R zero: S = 0 at every update
        if batch:
            res = est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
            q = res.quat_wxyz
        else:
            q = Estimator.update_batch(est, d["t"], d["acc"], d["gyr"], d["mag"]).quat_wxyz
        started = ~np.isnan(q[:, 0])
        assert started.sum() > len(q) - 10 and np.isfinite(q[started]).all()
        state = est.core.kalman_state(est.core.turn_rate_dps())
        assert state.refused_steps > 300 and est.core.updates == 0
        assert np.isfinite(est.core.kf.P).all() and all(math.isfinite(v) for v in state.sigma_deg)
        o = est.update(Sample(t_s=float(d["t"][-1]) + 0.05, accel_g=(0, 0, 1), gyro_dps=(0, 0, 0), mag_ut=(0, 20, -40)))
        assert o.kalman.refused_steps >= state.refused_steps  # reported live too


def test_absurd_readings_are_refused_and_the_orientation_stays_finite():
    """Finite readings so large that the innovation covariance overflows: refused and counted, not NaN."""
    d = synth(20.0, seed=3, rest_s=3.0)
    bad = (d["t"] > 8) & (d["t"] < 12)
    d["acc"][bad] *= 1e100
    d["mag"][bad] *= 1e100
    est = make_estimator("kalman9", "NED")
    res = est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    assert est.core.kf.singular_updates > 0
    assert np.isfinite(res.quat_wxyz[200:]).all() and np.isfinite(est.core.kf.P).all()


# -------------------------------------------------------------- the batch path is the live path

def awkward(d):
    """NaN rows, a magnetometer at a quarter of the rate, a gap, time going backwards, a NaN time."""
    d = {k: v.copy() for k, v in d.items()}
    n = len(d["t"])
    d["mag"][np.arange(n) % 4 != 1] = np.nan
    d["acc"][np.arange(n) % 7 == 3] = np.nan
    d["gyr"][300:310] = np.nan
    d["t"][2000:] += 1.0  # a 1 s gap
    d["t"][1500] -= 0.3  # backwards
    d["t"][1700] = np.nan
    return d


@pytest.mark.parametrize("alg", ["kalman9", "kalman6"])
def test_the_batch_path_equals_the_live_path_and_continues_like_it(alg):
    d = awkward(varied_run(30.0, seed=7))
    split = len(d["t"]) - 37  # the batch ends inside a fusion period: the live run continues it
    live, batch = make_estimator(alg, "NED"), make_estimator(alg, "NED")
    args = lambda sl: (d["t"][sl], d["acc"][sl], d["gyr"][sl], d["mag"][sl])  # noqa: E731
    want = Estimator.update_batch(live, *args(slice(None, split)))  # update() per sample
    got = batch.update_batch(*args(slice(None, split)))
    ok = ~np.isnan(want.quat_wxyz[:, 0])
    assert np.array_equal(ok, ~np.isnan(got.quat_wxyz[:, 0])) and ok.sum() > 2000
    close(got.quat_wxyz[ok], want.quat_wxyz[ok])
    close(got.angles_deg[ok][:, :3], want.angles_deg[ok][:, :3], rel=1e-11)
    close(got.gyro_offset_dps[ok], want.gyro_offset_dps[ok])
    a, b = batch.core, live.core
    assert np.allclose(a.q, b.q, rtol=0, atol=1e-12) and np.allclose(a.b, b.b, rtol=0, atol=1e-15)
    close(a.kf.P, b.kf.P)
    assert (a.updates, a.locks, a.initialised, a.at_rest) == (b.updates, b.locks, b.initialised, b.at_rest)
    assert batch.dropped == live.dropped and batch.skipped > 0
    assert (batch.clock.gaps, batch.clock.backwards, batch.clock.t_s) == (live.clock.gaps, live.clock.backwards,
                                                                           live.clock.t_s)
    # the live state the batch left behind: update() goes on exactly as after the live run
    outs = []
    for est in (batch, live):
        o = None
        for i in range(split, len(d["t"])):
            o = est.update(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                                  mag_ut=None if np.isnan(d["mag"][i]).all() else tuple(d["mag"][i])))
        outs.append(o)
    assert np.allclose(outs[0].quat_wxyz, outs[1].quat_wxyz, rtol=0, atol=1e-12)
    assert _counts_and_flags(outs[0]) == _counts_and_flags(outs[1])


def _counts_and_flags(o) -> dict:
    """Every bool and int of an Orientation's typed state (flags, Kalman internals, MagStatus, dropped)."""
    parts = {"flags": o.flags, "kalman": o.kalman, "mag_status": o.mag_status}
    out = {f"{k}.{f.name}": getattr(v, f.name) for k, v in parts.items() if v is not None for f in fields(v)}
    out["dropped"] = o.dropped
    return {k: v for k, v in out.items() if isinstance(v, (bool, int))}


# -------------------------------------------------------------- the garbage collector keeps running

@pytest.mark.parametrize("was_enabled", [True, False])
def test_the_batch_run_leaves_the_garbage_collector_alone(was_enabled):
    d = synth(20.0, rate_hz=200.0, seed=1)
    est = make_estimator("kalman9", "NED")
    enabled_in_loop = set()
    close_block = est.core.close_block

    def watched(blk):
        enabled_in_loop.add(gc.isenabled())
        close_block(blk)

    est.core.close_block = watched
    collections = []

    def count(phase, info):
        if phase == "start":
            collections.append(info["generation"])

    (gc.enable if was_enabled else gc.disable)()
    gc.callbacks.append(count)
    try:
        est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
        assert gc.isenabled() == was_enabled
    finally:
        gc.callbacks.remove(count)
        gc.enable()
    assert enabled_in_loop == {was_enabled}  # never paused, never switched on behind the caller's back
    if was_enabled:
        assert collections  # the collector ran during the batch


# -------------------------------------------------------------- no private names across modules

_NAMEDTUPLE_API = {"_make", "_replace", "_asdict", "_fields", "_field_defaults"}


def private_uses(root: Path) -> list[str]:
    """Private names (one leading underscore) a module takes from another module or object.

    Flags `from m import _x`, importing a private module (`m._y`), `module._x` for an imported module,
    and `obj._x` on anything but self, cls or a class of the same module (another object's privates).
    """
    bad = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        rel = path.relative_to(root.parent.parent).as_posix()
        own = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}

        def private(name):
            return name.startswith("_") and not name.startswith("__")

        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                bad += [f"{rel}:{node.lineno} imports {a.name}" for a in node.names
                        if any(private(p) for p in a.name.split("."))]
            elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
                if node.module and any(private(p) for p in node.module.split(".")):
                    bad.append(f"{rel}:{node.lineno} imports from {node.module}")
                bad += [f"{rel}:{node.lineno} imports {node.module}.{a.name}" for a in node.names if private(a.name)]
            elif isinstance(node, ast.Attribute) and private(node.attr) and node.attr not in _NAMEDTUPLE_API:
                base = node.value
                if isinstance(base, ast.Name) and (base.id in ("self", "cls") or base.id in own):
                    continue
                bad.append(f"{rel}:{node.lineno} uses {ast.unparse(node)}")
    return bad


def test_no_fusion_module_uses_another_modules_or_objects_private_names():
    assert private_uses(FUSION) == []


def test_the_private_name_scan_catches_each_kind(tmp_path):
    pkg = tmp_path / "studio" / "fusion"
    pkg.mkdir(parents=True)
    (pkg / "bad.py").write_text(
        "from numpy.linalg import _umath_linalg\n"
        "import numpy as np\n"
        "from studio.fusion import _helpers\n"
        "from studio.fusion._private import thing\n"
        "def f(est, kf):\n"
        "    est._t0 = 1.0\n"
        "    return kf._I, np._core\n")
    (pkg / "good.py").write_text(
        "from __future__ import annotations\n"
        "from typing import NamedTuple\n"
        "class B(NamedTuple):\n"
        "    a: int\n"
        "class C:\n"
        "    def __init__(self):\n"
        "        self._x = B._make([1])._replace(a=2)\n"
        "        C._shared = self.__class__\n")
    found = private_uses(pkg)
    assert all("bad.py" in f for f in found) and len(found) == 6, found


def fusion_import_graph(root: Path) -> dict[str, set[str]]:
    """Which studio.fusion modules each one imports (anywhere in it, functions included)."""
    mods = {p.stem for p in root.glob("*.py") if p.stem != "__init__"}
    graph = {}
    for m in mods:
        deps = set()
        for node in ast.walk(ast.parse((root / f"{m}.py").read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                if node.module == "studio.fusion":
                    deps |= {a.name for a in node.names if a.name in mods}
                elif node.module.startswith("studio.fusion."):
                    deps.add(node.module.split(".")[2])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[2] for a in node.names if a.name.startswith("studio.fusion.")}
        graph[m] = deps & mods
    return graph


def test_the_fusion_modules_import_one_another_without_a_cycle():
    graph = fusion_import_graph(FUSION)
    assert "kalman_batch" in graph["kalman"] and "error_state" in graph["kalman"]
    done, path = set(), []

    def visit(m):
        assert m not in path, " → ".join(path[path.index(m):] + [m])
        if m in done:
            return
        path.append(m)
        for dep in sorted(graph[m]):
            visit(dep)
        path.pop()
        done.add(m)

    for m in sorted(graph):
        visit(m)


def test_absurd_but_finite_readings_neither_raise_nor_poison_the_state():
    from studio.fusion import make_estimator
    from studio.samples import Sample

    est = make_estimator("kalman9", "NED")
    for i in range(300):
        est.update(Sample(t_s=i / 100, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=(20.0, 0.0, 40.0)))
    for i in range(300, 320):
        o = est.update(Sample(t_s=i / 100, accel_g=(1e200, 0.0, 1.0), gyro_dps=(1e200, 0.0, 0.0),
                              mag_ut=(1e200, 0.0, 40.0)))
    for i in range(320, 400):
        o = est.update(Sample(t_s=i / 100, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=(20.0, 0.0, 40.0)))
    assert o is not None and all(math.isfinite(c) for c in o.quat_wxyz)


def test_the_accelerometer_low_pass_is_scipys_butterworth():
    # the oracle: scipy.signal's second-order Butterworth at VQF's cut-off √2/(2π·τ), started in steady state
    from scipy.signal import butter, lfilter, lfilter_zi

    from studio.fusion.kalman import KalmanCore

    tau_s, T = 2.0, 0.025
    core = KalmanCore(True, KalmanParams(accel_lpf_s=tau_s, kalman9_lag_lpf_s=0.0))
    rng = np.random.default_rng(3)
    x = np.array([0.05, -0.02, 1.0]) + rng.normal(0, 0.3, (400, 3))
    x[150:] += [0.4, 0.0, 0.0]  # a step in the middle
    ours = np.array([core._low_pass(tuple(v), T) for v in x])
    b, a = butter(2, math.sqrt(2.0) / (2.0 * math.pi * tau_s), fs=1.0 / T)
    ref = np.column_stack([lfilter(b, a, x[:, i], zi=lfilter_zi(b, a) * x[0, i])[0] for i in range(3)])
    assert np.abs(ours - ref).max() < 1e-12
    # a second-order roll-off: 3 Hz shaking of 1 g comes through at about (f_c / 3 Hz)² of its size
    t = np.arange(4000) * T
    core2 = KalmanCore(True, KalmanParams(accel_lpf_s=tau_s, kalman9_lag_lpf_s=0.0))
    shake = np.column_stack([np.sin(2 * math.pi * 3.0 * t), np.zeros_like(t), np.ones_like(t)])
    out = np.array([core2._low_pass(tuple(v), T) for v in shake])
    fc = math.sqrt(2.0) / (2.0 * math.pi * tau_s)
    assert np.abs(out[2000:, 0]).max() < 1.2 * (fc / 3.0) ** 2


def test_the_low_pass_holds_at_a_zero_period_and_passes_through_past_nyquist():
    from studio.fusion.kalman import KalmanCore

    core = KalmanCore(True, KalmanParams(accel_lpf_s=1.5, kalman9_lag_lpf_s=0.0))
    for v in ((0.0, 0.0, 1.0), (0.3, 0.0, 1.0), (0.3, 0.0, 1.0)):
        y = core._low_pass(v, 0.025)
    # periods of no time (the clock went backwards) change nothing, however many there are
    assert all(core._low_pass((0.9, 0.9, 0.0), 0.0) == y for _ in range(50))
    # a cut-off past the period's Nyquist rate (τ = 1 ms at 40 Hz) would be unstable: the reading passes
    tiny = KalmanCore(True, KalmanParams(accel_lpf_s=0.001, kalman9_lag_lpf_s=0.0))
    outs = [tiny._low_pass((0.1 * k, 0.0, 1.0), 0.025) for k in range(200)]
    assert outs[-1] == (0.1 * 199, 0.0, 1.0) and all(math.isfinite(c) for o in outs for c in o)
    # and a long period (5 s, past Nyquist for τ = 1.5 s) too; the next normal period restarts the filter
    assert core._low_pass((0.0, 0.5, 1.0), 5.0) == (0.0, 0.5, 1.0)
    assert core._low_pass((0.0, 0.5, 1.0), 0.025) == pytest.approx((0.0, 0.5, 1.0), abs=1e-12)
    # a whole filter run with a tiny τ stays finite (a user's setting, not a tuned one)
    d = synth(20.0, seed=1)
    tiny_p = KalmanParams(accel_lpf_s=0.001, kalman9_lag_lpf_s=0.0)
    res = make_estimator("kalman9", "Android", params=tiny_p).update_batch(
        d["t"], d["acc"], d["gyr"], d["mag"])
    assert np.isfinite(res.quat_wxyz[200:]).all()

"""Timing health: rate, jitter, gaps, drops, reordering and clock drift on streams with known faults."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from studio.analysis.timing import TimingParams, clock_drift_ppm, timing_health

RATE_HZ = 100.0
JITTER_S = 50e-6


def faulty_stream(n: int = 20_000, seed: int = 0):
    """Board times k·T + jitter with runs of 1, 3 and 10 samples dropped and one pair swapped in arrival order."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    t = k / RATE_HZ + rng.normal(0.0, JITTER_S, n)
    drop = np.zeros(n, bool)
    drop[[1000]] = True
    drop[5000:5003] = True
    drop[12_000:12_010] = True
    t, seq = t[~drop], k[~drop]
    t[[300, 301]] = t[[301, 300]]  # one sample arrives late
    seq[[300, 301]] = seq[[301, 300]]
    return t, seq, 14, 3


def test_injected_faults_are_counted_exactly():
    t, seq, missing, gaps = faulty_stream()
    h = timing_health(t, seq)
    assert h.gaps == gaps
    assert h.missing_samples == missing
    assert h.dropped_seq == missing
    assert h.out_of_order == 1
    assert h.seq_out_of_order == 1
    assert h.duplicate_timestamps == 0 and h.seq_duplicates == 0
    assert h.samples == len(t)
    # the longest period is the 10-sample dropout: 11 periods
    assert h.period_max_s == pytest.approx(11 / RATE_HZ, abs=5 * JITTER_S)


def test_rate_counts_the_missing_samples_in():
    t, seq, missing, _ = faulty_stream()
    h = timing_health(t, seq)
    true_intervals = (len(t) - 1) + missing
    span = t.max() - t.min()
    assert h.rate_hz == pytest.approx(true_intervals / span, rel=1e-12)
    # and that is the board's real rate, up to the jitter of the two end samples
    assert abs(h.rate_hz - RATE_HZ) < RATE_HZ * 6 * JITTER_S / span
    naive = (len(t) - 1) / span
    assert naive < RATE_HZ - 0.05  # ignoring the drops would have been visibly wrong


def test_jitter_is_the_std_of_the_regular_periods():
    t, seq, _, _ = faulty_stream()
    h = timing_health(t, seq)
    d = np.diff(np.sort(t))
    regular = d[d <= 1.5 / RATE_HZ]
    assert h.period_std_s == pytest.approx(float(np.std(regular)), rel=1e-12)
    assert h.period_std_s == pytest.approx(math.sqrt(2) * JITTER_S, rel=0.05)  # two independent jitters
    assert h.nominal_rate_hz == pytest.approx(RATE_HZ, rel=1e-4)
    assert h.period_mean_s == pytest.approx(1 / RATE_HZ, rel=1e-4)


def test_histogram_accounts_for_every_period():
    t, seq, _, _ = faulty_stream()
    h = timing_health(t, seq)
    hist = h.histogram
    assert len(hist.edges_s) == len(hist.counts) + 1 == 61
    assert sum(hist.counts) + hist.below + hist.above == len(t) - 1
    assert hist.above >= 3  # the gaps
    assert hist.edges_s[0] < 1 / RATE_HZ < hist.edges_s[-1]
    peak = int(np.argmax(hist.counts))
    assert hist.edges_s[peak] <= 1 / RATE_HZ + 2 * JITTER_S and hist.edges_s[peak + 1] >= 1 / RATE_HZ - 2 * JITTER_S


def test_wrapping_uint8_sequence_numbers():
    k = np.arange(3000)
    keep = np.ones(3000, bool)
    keep[[255, 256, 700]] = False  # two dropped right across a wrap, one elsewhere
    seq = (k[keep] % 256).tolist()
    h = timing_health(k[keep] / 50.0, seq)
    assert h.dropped_seq == 3
    assert h.seq_out_of_order == 0
    assert h.gaps == 2 and h.missing_samples == 3
    h16 = timing_health(k[keep] / 50.0, k[keep] % 65536, params=TimingParams(seq_modulus=65536))
    assert h16.dropped_seq == 3


def test_sequence_numbers_may_be_missing_in_places():
    h = timing_health(np.arange(10) / 10.0, [0, 1, None, 3, 4, 5, 7, 8, 9, 10])
    assert h.dropped_seq == 2  # 2 never arrived (its sample had none), 6 was dropped
    assert timing_health(np.arange(10) / 10.0).dropped_seq is None


def test_a_duplicated_timestamp_is_not_a_period():
    t = np.array([0.0, 0.01, 0.02, 0.02, 0.03, 0.04])
    h = timing_health(t)
    assert h.duplicate_timestamps == 1
    assert h.period_min_s == pytest.approx(0.01)
    assert h.gaps == 0 and h.rate_hz == pytest.approx(100.0)


def test_nominal_rate_given_changes_what_a_gap_is():
    t = np.arange(1000) / 100.0  # a clean 100 Hz stream...
    h = timing_health(t, nominal_rate_hz=200.0)  # ...judged against a 200 Hz promise: every period is a gap
    assert h.gaps == 999 and h.missing_samples == 999
    assert h.rate_hz == pytest.approx(200.0)


def host_times(t_board: np.ndarray, drift_ppm: float, seed: int) -> np.ndarray:
    """Host arrival times: a host clock at (1 − drift) per board second, 8-sample USB chunks, latency of
    1–3 ms plus 2 % scheduler stalls of up to 80 ms, and a busy host over the last 15 % of the session
    (every chunk 15 ms later). Never early."""
    rng = np.random.default_rng(seed)
    n = len(t_board)
    host = 1234.5 + t_board / (1.0 + drift_ppm * 1e-6)
    chunk_end = np.minimum((np.arange(n) // 8) * 8 + 7, n - 1)
    latency = rng.uniform(1e-3, 3e-3, n) + (rng.random(n) < 0.02) * rng.uniform(0, 0.08, n)
    latency += np.where(t_board > 0.85 * t_board.max(), 0.015, 0.0)
    return host[chunk_end] + latency[chunk_end]


@pytest.mark.parametrize("drift", [40.0, -120.0])
def test_clock_drift_from_the_lower_envelope(drift):
    t = np.arange(60_000) / 100.0 + np.random.default_rng(1).normal(0, 20e-6, 60_000)  # 10 min
    host = host_times(t, drift, seed=2)
    h = timing_health(t, host_t_s=host)
    assert h.drift_ppm == pytest.approx(drift, abs=1.0)
    assert h.drift_windows_used == 20
    # a plain least-squares line through every sample is pulled off by the busy stretch; the envelope is not
    slope = np.polyfit(t, host - t, 1)[0]
    assert abs((1 / (1 + slope) - 1) * 1e6 - drift) > 10.0


def test_drift_needs_host_times_and_a_span():
    t = np.arange(100) / 100.0
    assert timing_health(t).drift_ppm is None
    assert clock_drift_ppm(t[:2], t[:2]) == (None, 0)
    assert clock_drift_ppm(np.zeros(10), np.arange(10.0)) == (None, 0)


def test_contract_keys_first():
    t, seq, _, _ = faulty_stream(3000)
    js = timing_health(t, seq).to_json()
    assert list(js)[:5] == ["rate_hz", "period_std_s", "period_max_s", "gaps", "drift_ppm"]
    assert isinstance(js["gaps"], int)


def test_degenerate_streams_do_not_crash():
    for t in ([], [1.0], [1.0, 1.0, 1.0], [np.nan, np.nan], None):
        h = timing_health(t)
        assert h.rate_hz is None and h.gaps == 0
    h = timing_health([0.0, 0.01, 0.02, np.nan, 0.04, 0.05])
    assert h.samples == 5 and h.gaps == 1 and h.missing_samples == 1  # a NaN time is a missing sample's worth


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, st.integers(0, 120), elements=st.floats(allow_nan=True, allow_infinity=True)),
       st.lists(st.one_of(st.none(), st.integers(0, 2**40)), max_size=120))
def test_garbage_never_crashes(t, seq):
    h = timing_health(t, seq, host_t_s=t[::-1] if len(t) else None)
    assert h.gaps >= 0 and h.missing_samples >= 0 and h.out_of_order >= 0
    if h.rate_hz is not None:
        assert h.rate_hz > 0

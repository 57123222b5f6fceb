"""`NxpV7Estimator`: one NXP V7 algorithm as a live estimator, sample by sample; `NxpV7Set`: all six on one shared data path.

An `NxpV7Engine` buffers N = round(rate/40) samples, runs NXP's data path on them (`step_inputs`) and
NXP's stored or live magnetic calibration (`magcal.live_step`) once, then one fusion step
(`steps.fusion_step`) of each algorithm attached to it, and answers every sample with each algorithm's
newest step's orientation: fed the rows of an input one by one it gives what `run_nxp_v7` gives for
them. The rate comes from `rate_hz`, else from the median spacing of the first `RATE_SAMPLES` sample
times (those samples wait, and answer None, until it is known). On the board one data path and one
calibration feed whichever algorithm runs, so sharing them changes no algorithm's output; it makes the
six cost about one (the live pipeline runs all six for every board).

In the live pipeline (`update_live`) the magnetometer is read as the board sent it and the page's
magnetic calibration, when one is in use, is NXP's stored calibration; without one NXP's live
calibration runs (from power-on again whenever a stored one stops being used).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from studio.estimator_state import MagStatus
from studio.fusion.estimator import Estimator, finite_or_none
from studio.fusion.nxp_v7 import kalman, magcal
from studio.fusion.nxp_v7.angles import angles_deg
from studio.fusion.nxp_v7.batch import (STORED_MODEL, StoredCalibration, as_reported, step_constants,
                                        stored_for_frame)
from studio.fusion.nxp_v7.data_path import FRAME_CODES, apply_calibration, oversample_for, step_inputs
from studio.fusion.nxp_v7.f32 import F
from studio.fusion.nxp_v7.steps import ALGORITHM_CODES, Q6AG, Q9, fusion_step, new_step_state
from studio.fusion.nxp_v7.table import SENSORS_READ, sample_rate_hz, stored_calibration
from studio.samples import Orientation, Sample

RATE_SAMPLES = 16
"""Samples whose times set the rate when none is given."""
_NAN3 = (math.nan, math.nan, math.nan)
_UNSEEN = object()
_AFTER_TIME = tuple(f.name for f in dataclasses.fields(Orientation))[1:]
"""Every field of an Orientation but its first, `t_s`: each sample's answer is the newest step's at its time."""


class NxpV7Engine:
    """NXP's data path and magnetic calibration for the NXP algorithms attached to it (all fed the same
    samples): the step means, gyro FIFOs and live calibration once per fusion step, then each one's step."""

    def __init__(self, frame: str, rate_hz: float | None = None, oversample: int | None = None,
                 calibration: StoredCalibration | None = None) -> None:
        self.frame = frame
        self.algorithms: list[NxpV7Estimator] = []
        self.dropped = {"time": 0, "accel": 0, "gyro": 0, "mag": 0, "pressure": 0}
        """Non-finite readings dropped (every attached algorithm's `dropped`: they read the same samples)."""
        self._rate_hz = rate_hz
        self._oversample = oversample
        self._reads_mag = False
        self._magnetic: Any = _UNSEEN
        """The page's calibration `use` last saw (MagCalibration values are frozen: the same one, the same stored)."""
        self.calibration = calibration
        self.reset()

    def attach(self, algorithm: NxpV7Estimator) -> None:
        """One more algorithm fed by this data path (from the engine's next step on)."""
        self.algorithms.append(algorithm)
        self._reads_mag = self._reads_mag or algorithm.reads_mag
        if self._n is not None:
            algorithm.start(self._rate, self._n)

    @property
    def calibration(self) -> StoredCalibration | None:
        """NXP's stored calibration in use (None: NXP's live calibration)."""
        return self._calibration

    @calibration.setter
    def calibration(self, stored: StoredCalibration | None) -> None:
        self._calibration = stored
        self._stored = None if stored is None else stored_for_frame(stored, self.frame)

    def reset(self) -> None:
        """Power-on again: no samples, no steps, NXP's live calibration from scratch, every algorithm's state fresh."""
        self._rows: list[tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []
        self._waiting: list[tuple[Any, Any, Any, Any]] = []
        self._times: list[float] = []
        self._n: int | None = None
        self._k = 0
        self._live = magcal.new_live_state()
        self._event = np.zeros(magcal.EVENT_COLUMNS, dtype=np.float64)
        self.magcal_events: list[magcal.MagcalEvent] = []
        """NXP's live calibration's solver completions so far (steps counted from the last reset)."""
        for name in self.dropped:
            self.dropped[name] = 0
        for algorithm in self.algorithms:
            algorithm.clear()
        if self._rate_hz is not None:
            self._start(self._rate_hz)

    def _start(self, rate_hz: float) -> None:
        self._rate = rate_hz
        self._n = oversample_for(rate_hz, self._oversample)
        loop_hz = step_constants(0, rate_hz, self._n)[0]  # the fusion rate: the same for every algorithm
        self._interval, self._ageing = magcal.loop_constants(loop_hz)
        for algorithm in self.algorithms:
            algorithm.start(rate_hz, self._n)

    @property
    def oversample(self) -> int | None:
        """N, the samples per fusion step (None while the rate is still being measured)."""
        return self._n

    def use(self, magnetic) -> None:
        """The page's magnetic calibration in use (a MagCalibration or None) becomes NXP's stored one."""
        if magnetic is self._magnetic:
            return
        self._magnetic = magnetic
        stored = stored_calibration(magnetic) if magnetic is not None and magnetic.is_calibrated else None
        if stored != self._calibration:
            if self._calibration is not None and stored is None:
                self._live = magcal.new_live_state()  # NXP's live calibration starts again from power-on
            self.calibration = stored

    def feed(self, t_s: float | None, accel_g, gyro_dps, mag_ut) -> bool:
        """One sample; True when the algorithms answer it (`NxpV7Estimator.answer`), False while the rate is measured."""
        if self._n is None:
            self._waiting.append((t_s, accel_g, gyro_dps, mag_ut))
            if t_s is not None and math.isfinite(t_s):
                self._times.append(t_s)
            if len(self._waiting) < RATE_SAMPLES:
                return False
            self._start(sample_rate_hz(np.array(self._times)))
            waiting, self._waiting = self._waiting, []
            for row in waiting:
                self._add(*row)
            return True
        self._add(t_s, accel_g, gyro_dps, mag_ut)
        return True

    def _reading(self, v, name: str) -> tuple[float, ...]:
        v, bad = finite_or_none(v)
        self.dropped[name] += bad
        return _NAN3 if v is None else v  # NXP reads a missing value as 0 counts

    def _add(self, t_s, accel_g, gyro_dps, mag_ut) -> None:
        self._rows.append((self._reading(accel_g, "accel"), self._reading(gyro_dps, "gyro"),
                           self._reading(mag_ut, "mag")))
        if len(self._rows) == self._n:
            self._step(t_s)
            self._rows = []

    def _step(self, t_s: float | None) -> None:
        acc, gyr, mag = (np.array(col, dtype=np.float64) for col in zip(*self._rows))
        ins = step_inputs(acc, gyr, mag, self.frame, self._n)
        k = self._k
        uncalibrated = (ins.mag_ut[0], 0, F(magcal.DEFAULT_FIELD_UT))
        if self._stored is not None:
            v, w, field = self._stored
            calibrated = (apply_calibration(ins.mag_ut, v, w)[0], STORED_MODEL, field)
        elif self._reads_mag:
            bc = np.zeros(3, dtype=np.float32)
            if magcal.live_step(k, ins.mag_counts[0].astype(np.int64), ins.mag_ut[0], self._interval, self._ageing,
                                bc, self._event, *self._live):
                self.magcal_events.append(magcal.event_of(self._event))
            fstate, istate = self._live[2], self._live[3]
            calibrated = (bc, int(istate[magcal.I_VALID]), F(fstate[magcal.F_FIELD]))
        mag_status = None
        if self._stored is not None or self._reads_mag:  # NXP never refuses the field: always in use, judged by nothing
            bc, valid, field = calibrated
            mag_status = MagStatus(False, field_ut=float(np.linalg.norm(bc.astype(np.float64))),
                                   reference_field_ut=float(field) if valid else math.nan)
        quats = np.empty((len(self.algorithms), 4), dtype=np.float32)
        for i, algorithm in enumerate(self.algorithms):
            # with a stored calibration every algorithm reads it; NXP's live one changes only those reading the field
            mag_in = calibrated if self._stored is not None or algorithm.reads_mag else uncalibrated
            quats[i] = algorithm.fuse(k, ins, *mag_in)
        angles = angles_deg(quats.astype(np.float64), self.frame)  # one call for every algorithm's step
        for i, algorithm in enumerate(self.algorithms):
            algorithm.present(t_s, as_reported(algorithm.name, angles[i:i + 1], k)[0], mag_status)
        self._k += 1


class NxpV7Estimator(Estimator):
    """NXP V7.20's algorithm `code` (Q3 … Q9) live: one fusion step per N samples, NXP's state as the batch's.

    engine: share another data path (`NxpV7Set`; it is then fed there and its rate, oversample and
    calibration are the engine's); without one the estimator has its own."""

    def __init__(self, code: str, frame: str = "NED", rate_hz: float | None = None, oversample: int | None = None,
                 calibration: StoredCalibration | None = None, engine: NxpV7Engine | None = None) -> None:
        if code not in ALGORITHM_CODES:
            raise ValueError(f"unknown NXP algorithm {code!r}; choose one of {', '.join(ALGORITHM_CODES)}")
        self.name = code
        self.has_gyro_offset = ALGORITHM_CODES[code] in (Q6AG, Q9)
        self.reads_mag = "mag_ut" in SENSORS_READ[code]
        super().__init__(frame)
        self.engine = engine if engine is not None else NxpV7Engine(self.frame, rate_hz, oversample, calibration)
        if self.engine.frame != self.frame:
            raise ValueError(f"an {self.frame} estimator cannot share an {self.engine.frame} engine")
        self.dropped = self.engine.dropped
        self.clear()
        self.engine.attach(self)

    # ------------------------------------------------------------- the estimator's interface

    def reset(self) -> None:
        """Power-on again (an estimator sharing an engine resets it, with every algorithm on it)."""
        self.engine.reset()

    @property
    def oversample(self) -> int | None:
        """N, the samples per fusion step (None while the rate is still being measured)."""
        return self.engine.oversample

    @property
    def magcal_events(self) -> list[magcal.MagcalEvent]:
        """NXP's live calibration's solver completions so far (steps counted from the last reset)."""
        return self.engine.magcal_events

    def update_live(self, sample: Sample, raw: Sample, magnetic) -> Orientation | None:
        """The magnetometer as the board sent it (`raw`), the calibration in use as NXP's stored one."""
        self.engine.use(magnetic)
        return self._fed(sample.t_s, sample.accel_g, sample.gyro_dps, raw.mag_ut)

    def update(self, sample: Sample) -> Orientation | None:
        return self._fed(sample.t_s, sample.accel_g, sample.gyro_dps, sample.mag_ut)

    def _fed(self, t_s, accel_g, gyro_dps, mag_ut) -> Orientation | None:
        if len(self.engine.algorithms) != 1:
            raise RuntimeError(f"{self.name} shares its data path: feed the NxpV7Set it belongs to")
        return self.answer(t_s) if self.engine.feed(t_s, accel_g, gyro_dps, mag_ut) else None

    def _reset_counts(self) -> None:
        self.clock.reset()  # `dropped` is the engine's, zeroed by its reset

    # ------------------------------------------------------------- driven by the engine

    def clear(self) -> None:
        """The algorithm's power-on state (the engine's reset)."""
        self._state = new_step_state()
        self._newest: Orientation | None = None

    def start(self, rate_hz: float, n: int) -> None:
        """The rate is known: the algorithm's constants for N = `n` samples per step."""
        self._c = ALGORITHM_CODES[self.name]
        _, self._params, self._flpf = step_constants(self._c, rate_hz, n)

    def fuse(self, k: int, ins, bc, valid: int, field) -> np.ndarray:
        """Fusion step `k` on the step's inputs and calibrated field `bc`; the reported quaternion (float32)."""
        r, work, st, q = self._state
        fusion_step(self._c, FRAME_CODES[self.frame], k, ins.accel_g[0], np.ascontiguousarray(bc, dtype=np.float32),
                    ins.gyro_dps[0], ins.gyro_counts[0], valid, field, self._params, self._flpf, r, work, st, q)
        return q

    def present(self, t_s: float | None, angles: np.ndarray, mag_status: MagStatus | None) -> None:
        """The newest step's orientation, NXP's reported `angles` (roll, pitch, yaw, compass) with it, and the
        field's status (the step's, for the algorithms reading the field)."""
        st, q = self._state[2], self._state[3]
        quat = tuple(float(c) for c in q)
        roll, pitch, yaw, compass = (float(a) for a in angles)
        state = {}
        if self.has_gyro_offset:
            state["gyro_offset_dps"] = tuple(float(st[kalman.B + i]) for i in range(3))
        if self.reads_mag:
            state["mag_status"] = mag_status
        self._newest = o = self._orientation(t_s, quat, (roll, pitch, yaw, compass), **state)
        self._rest = tuple(getattr(o, name) for name in _AFTER_TIME)

    def answer(self, t_s: float | None) -> Orientation | None:
        """The newest step's orientation at the sample time `t_s` (None before the first step)."""
        o = self._newest
        if o is None:
            return None
        return o if o.t_s == t_s else Orientation(t_s, *self._rest)  # dataclasses.replace's cost, halved


class NxpV7Set:
    """NXP's algorithms `codes` live on one shared engine (what the live pipeline runs): one data path and one
    magnetic calibration per board instead of one per algorithm, each algorithm's output unchanged."""

    def __init__(self, frame: str, codes: tuple[str, ...] = tuple(ALGORITHM_CODES)) -> None:
        self.engine = NxpV7Engine(frame)
        self.estimators = {code: NxpV7Estimator(code, frame, engine=self.engine) for code in codes}

    def reset(self) -> None:
        self.engine.reset()

    def update_live(self, sample: Sample, raw: Sample, magnetic) -> dict[str, Orientation]:
        """Every algorithm's orientation after the calibrated `sample` (raw field as the board sent it,
        `magnetic` the calibration in use as NXP's stored one); empty while the rate is being measured."""
        self.engine.use(magnetic)
        if not self.engine.feed(sample.t_s, sample.accel_g, sample.gyro_dps, raw.mag_ut):
            return {}
        out = {}
        for code, estimator in self.estimators.items():
            o = estimator.answer(sample.t_s)
            if o is not None:
                out[code] = o
        return out


WARM_UP_RATE_HZ = 100.0
"""Rate of the made-up samples `compile_kernels` runs, Hz."""


def compile_kernels(frame: str = "NED") -> None:
    """Runs every NXP algorithm on made-up samples, with NXP's live calibration and then a stored one, so
    that numba compiles the kernels of both paths (or loads them from its on-disk cache) here rather
    than at a live board's first fusion step (the pipeline calls it off its reader thread at each start; once
    the kernels are in the process it takes a few ms)."""
    from studio.calibration.magnetic import MagCalibration

    engine = NxpV7Set(frame)
    stored = MagCalibration(model=10, hard_iron_ut=(10.0, -5.0, 20.0), field_ut=50.0)
    steps = RATE_SAMPLES + 4 * oversample_for(WARM_UP_RATE_HZ, None)
    for magnetic in (None, stored):
        engine.reset()
        for i in range(steps):
            angle = 0.01 * i
            mag = (30.0 * math.cos(angle), 30.0 * math.sin(angle), -35.0)
            sample = Sample(t_s=i / WARM_UP_RATE_HZ, accel_g=(0.0, 0.0, 1.0), gyro_dps=(1.0, -0.5, 0.2), mag_ut=mag)
            engine.update_live(sample, sample, magnetic)


"""`NxpV7Estimator`: one NXP V7 algorithm as a live estimator, sample by sample, with the batch path's step functions.

It buffers N = round(rate/40) samples, runs NXP's data path on them (`step_inputs`), NXP's stored or live
magnetic calibration (`magcal.live_step`) and one fusion step (`steps.fusion_step`), and answers every
sample with the newest step's orientation: fed the rows of an input one by one it gives what
`run_nxp_v7` gives for them. The rate comes from `rate_hz`, else from the median spacing of the first
`RATE_SAMPLES` sample times (those samples wait, and answer None, until it is known).

In the live pipeline (`update_live`) the magnetometer is read as the board sent it and the page's
magnetic calibration, when one is in use, is NXP's stored calibration; without one NXP's live
calibration runs (from power-on again whenever a stored one stops being used).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from studio.estimator_state import MagStatus
from studio.fusion.estimator import Estimator, finite_or_none
from studio.fusion.nxp_v7 import kalman, magcal
from studio.fusion.nxp_v7.batch import (STORED_MODEL, StoredCalibration, reported_angles, step_constants,
                                        stored_for_frame)
from studio.fusion.nxp_v7.data_path import FRAME_CODES, apply_calibration, oversample_for, step_inputs
from studio.fusion.nxp_v7.f32 import F
from studio.fusion.nxp_v7.steps import ALGORITHM_CODES, Q6AG, Q9, fusion_step, new_step_state
from studio.fusion.nxp_v7.table import SENSORS_READ, sample_rate_hz, stored_calibration
from studio.samples import Orientation, Sample

RATE_SAMPLES = 16
"""Samples whose times set the rate when none is given."""
_NAN3 = (math.nan, math.nan, math.nan)


class NxpV7Estimator(Estimator):
    """NXP V7.20's algorithm `code` (Q3 … Q9) live: one fusion step per N samples, NXP's state as the batch's."""

    def __init__(self, code: str, frame: str = "NED", rate_hz: float | None = None, oversample: int | None = None,
                 calibration: StoredCalibration | None = None) -> None:
        if code not in ALGORITHM_CODES:
            raise ValueError(f"unknown NXP algorithm {code!r}; choose one of {', '.join(ALGORITHM_CODES)}")
        self.name = code
        self.has_gyro_offset = ALGORITHM_CODES[code] in (Q6AG, Q9)
        self._reads_mag = "mag_ut" in SENSORS_READ[code]
        self._rate_hz = rate_hz
        self._oversample = oversample
        self._calibration = calibration
        super().__init__(frame)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._rows: list[tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []
        self._waiting: list[Sample] = []
        self._times: list[float] = []
        self._n: int | None = None
        self._k = 0
        self._live = magcal.new_live_state()
        self._state = new_step_state()
        self._event = np.zeros(magcal.EVENT_COLUMNS, dtype=np.float64)
        self.magcal_events: list[magcal.MagcalEvent] = []
        """NXP's live calibration's solver completions so far (steps counted from the last reset)."""
        self._newest: Orientation | None = None
        if self._rate_hz is not None:
            self._start(self._rate_hz)

    def _start(self, rate_hz: float) -> None:
        self._n = oversample_for(rate_hz, self._oversample)
        self._c = ALGORITHM_CODES[self.name]
        self._loop_hz, self._params, self._flpf = step_constants(self._c, rate_hz, self._n)
        self._interval, self._ageing = magcal.loop_constants(self._loop_hz)

    @property
    def oversample(self) -> int | None:
        """N, the samples per fusion step (None while the rate is still being measured)."""
        return self._n

    def update_live(self, sample: Sample, raw: Sample, magnetic) -> Orientation | None:
        """The magnetometer as the board sent it (`raw`), the calibration in use as NXP's stored one."""
        stored = stored_calibration(magnetic) if magnetic is not None and magnetic.is_calibrated else None
        if stored != self._calibration:
            if self._calibration is not None and stored is None:
                self._live = magcal.new_live_state()  # NXP's live calibration starts again from power-on
            self._calibration = stored
        return self.update(dataclasses.replace(sample, mag_ut=raw.mag_ut))

    def update(self, sample: Sample) -> Orientation | None:
        if self._n is None:
            self._waiting.append(sample)
            if sample.t_s is not None and math.isfinite(sample.t_s):
                self._times.append(sample.t_s)
            if len(self._waiting) < RATE_SAMPLES:
                return None
            self._start(sample_rate_hz(np.array(self._times)))
            waiting, self._waiting = self._waiting, []
            for s in waiting:
                out = self._add(s)
            return out
        return self._add(sample)

    def _reading(self, v, name: str) -> tuple[float, ...]:
        v, bad = finite_or_none(v)
        self.dropped[name] += bad
        return _NAN3 if v is None else v  # NXP reads a missing value as 0 counts

    def _add(self, sample: Sample) -> Orientation | None:
        self._rows.append((self._reading(sample.accel_g, "accel"), self._reading(sample.gyro_dps, "gyro"),
                           self._reading(sample.mag_ut, "mag")))
        if len(self._rows) == self._n:
            self._step(sample.t_s)
            self._rows = []
        o = self._newest
        if o is None:
            return None
        return o if o.t_s == sample.t_s else dataclasses.replace(o, t_s=sample.t_s)

    def _step(self, t_s: float | None) -> None:
        acc, gyr, mag = (np.array(col, dtype=np.float64) for col in zip(*self._rows))
        ins = step_inputs(acc, gyr, mag, self.frame, self._n)
        k = self._k
        if self._calibration is not None:
            v, w, field = stored_for_frame(self._calibration, self.frame)
            bc = apply_calibration(ins.mag_ut, v, w)[0]
            valid = STORED_MODEL
        elif self._reads_mag:
            bc = np.zeros(3, dtype=np.float32)
            if magcal.live_step(k, ins.mag_counts[0].astype(np.int64), ins.mag_ut[0], self._interval, self._ageing,
                                bc, self._event, *self._live):
                self.magcal_events.append(magcal.event_of(self._event))
            fstate, istate = self._live[2], self._live[3]
            valid, field = int(istate[magcal.I_VALID]), F(fstate[magcal.F_FIELD])
        else:  # the algorithm never reads the field: NXP's calibration cannot change its output
            bc, valid, field = ins.mag_ut[0], 0, F(magcal.DEFAULT_FIELD_UT)
        r, work, st, q = self._state
        fusion_step(self._c, FRAME_CODES[self.frame], k, ins.accel_g[0], np.ascontiguousarray(bc, dtype=np.float32),
                    ins.gyro_dps[0], ins.gyro_counts[0], valid, field, self._params, self._flpf, r, work, st, q)
        self._k += 1
        quat = tuple(float(c) for c in q)
        roll, pitch, yaw, compass = (float(a) for a in reported_angles(self.name, q[None, :], self.frame, k)[0])
        state = {}
        if self.has_gyro_offset:
            state["gyro_offset_dps"] = tuple(float(st[kalman.B + i]) for i in range(3))
        if self._reads_mag:  # NXP never refuses the field: it is always in use, and judged by nothing
            state["mag_status"] = MagStatus(False, field_ut=float(np.linalg.norm(bc.astype(np.float64))),
                                            reference_field_ut=float(field) if valid else math.nan)
        self._newest = self._orientation(t_s, quat, (roll, pitch, yaw, compass), **state)

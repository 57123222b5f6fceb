"""The simulated board speaking the NXP Sensor Fusion Toolbox protocol (V7 layouts), obeying its commands.

Like a V7 board it runs its own fusion (the studio estimator for the selected NXP algorithm, with
`fusion="nxp_v7"` NXP V7.20's own algorithm, or the identity quaternion while none is available),
throttles packets to at most 40 per second, keeps a magnetic buffer and a 4-element hard-iron calibration, and streams per iteration: type 1 always,
then 2 (DB+), 3 (VG+), 4 (RPC+), 5 (ALT+, when the reading has pressure), 6 (one multiplexed
variable), 7 (Q6AG/Q9) and 8 (after reset and after a PAnn capture). Commands arrive through
`on_host_bytes`: algorithm selection, packet on/off, RST, PAnn; save/erase and perturbations are
accepted and ignored. Sensor vectors go out in the selected frame's device axes and sign, as the
NXP firmware aligns them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_protocol import nxp
from studio.samples import Sample
from studio.simulator.reading import SensorScales, SimReading

_IDENTITY_COUNTS = (30000, 0, 0, 0)
FUSIONS = ("studio", "nxp_v7")
_MAX_PACKET_HZ = 40.0


@dataclass(frozen=True, slots=True)
class NxpBoardParams:
    """How the emulated NXP board is built and starts."""

    algorithm: str = "Q9"
    """Quaternion type at power-on (NXP code). V7's comment intends "the most sophisticated supported"."""
    frame: str = "NED"
    """Coordinate system the firmware was built for: NED, Android or Win8."""
    firmware_build: int = 720
    board_id: int = 5
    """FRDM-K64F."""
    shield_id: int = 2
    """FRDM-STBC-AGM01."""
    debug: bool = True
    angular_rate: bool = True
    rpc: bool = True
    altitude: bool = True
    max_packet_hz: float = _MAX_PACKET_HZ
    """V7's MAXPACKETRATEHZ; readings beyond it are fused but not sent."""
    calibrate_every: int = 40
    """Packets between hard-iron fits (default 40 ≈ 1 s)."""
    min_fit_points: int = 24
    """Filled buffer bins needed before the first fit."""
    fusion: str = "studio"
    """Whose fusion the board runs: "studio" (the studio's filter for the NXP code, nxp.STUDIO_ALGORITHMS) or
    "nxp_v7" (NXP V7.20's own algorithm, studio.fusion.nxp_v7, with NXP's live calibration on top of the field
    the board sends: a board whose firmware is NXP's library)."""


def _altitude_m(pressure_pa: float) -> float:
    # MPL3115 barometric formula (its altimeter mode), sea-level pressure 101326 Pa.
    return 44330.77 * (1.0 - (pressure_pa / 101326.0) ** 0.1902632)


class NxpEmulator:
    """Encodes SimReadings as an NXP board would and reacts to Toolbox commands."""

    dialect = "nxp"

    def __init__(self, params: NxpBoardParams = NxpBoardParams()) -> None:
        if params.algorithm not in nxp.ALGORITHM_FLAGS:
            raise ValueError(f"unknown NXP algorithm {params.algorithm!r}")
        if params.frame not in nxp.FRAME_FLAGS:
            raise ValueError(f"unknown frame {params.frame!r}; choose NED, Android or Win8")
        if params.fusion not in FUSIONS:
            raise ValueError(f"unknown board fusion {params.fusion!r}; choose {' or '.join(FUSIONS)}")
        self.params = params
        self.algorithm = params.algorithm
        self.frame = params.frame
        self.enabled = {"DB": params.debug, "VG": params.angular_rate, "RPC": params.rpc, "ALT": params.altitude}
        self.rate_hz: float | None = None
        self.matcher = nxp.CommandMatcher()
        self.commands_seen: list[str] = []
        self._packet_number = 0
        self._throttle = 1000.0  # the first reading is sent
        self._last_t_s: float | None = None
        self._pending_accel_cal: int | None = 12  # V7 sends a type-8 reset report (location 12) after power-on
        self._capture: tuple[int, float, list] | None = None
        self._stored: dict[int, tuple[float, float, float]] = {}
        self.resets = 0
        self._reset_state()

    # ------------------------------------------------------------------------------------------
    def hello(self, board_name: str, rate_hz: float, scales: SensorScales | None = None) -> bytes:
        """An NXP board announces nothing: it just streams. Records the fusion rate for the throttle."""
        self.rate_hz = float(rate_hz)
        return b""

    def on_host_bytes(self, data: bytes) -> bytes:
        """Applies any commands in `data` (no alignment needed). The board never replies in words."""
        for name in self.matcher.feed(data):
            self.commands_seen.append(name)
            self._apply(name)
        return b""

    def encode(self, reading: SimReading) -> bytes:
        """Fuses `reading`; returns one iteration's packets, or b"" when the 40 Hz throttle skips it."""
        mag_raw = np.array(reading.mag_ut, dtype=float)
        mag_cal = self._inv_w @ (mag_raw - self._v)
        self._bin(reading.mag_counts, mag_raw)
        sample = Sample(t_s=reading.t_s, seq=reading.seq, accel_g=reading.accel_g, gyro_dps=reading.gyro_dps,
                        mag_ut=tuple(float(c) for c in mag_cal), pressure_pa=reading.pressure_pa,
                        temperature_c=reading.temperature_c)
        orientation = self._fuse(sample)
        if self._capture is not None:
            self._capture_step(reading)
        if not self._due(reading.t_s):
            return b""
        return self._iteration(reading, mag_cal, orientation)

    # ------------------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        self._estimator = self._make_estimator()
        self._v = np.zeros(3)
        self._inv_w = np.eye(3)
        self._b_ut = 50.0
        self._fit_error_pct = 1000.0
        self._inclination_deg = 0.0
        size_x, size_y = nxp.MAGBUFF_V7
        self._buffer: dict[int, tuple[int, int, int]] = {}
        self._n_bins = size_x * size_y
        self._mag_id = 0
        self._since_fit = 0
        self._centre = np.zeros(3)
        self._n_binned = 0
        self._fitted = False

    def _make_estimator(self):
        try:
            from studio.fusion import make_estimator

            if self.params.fusion == "nxp_v7":
                return make_estimator(self.algorithm, self.frame, rate_hz=self.rate_hz)
            return make_estimator(nxp.STUDIO_ALGORITHMS[self.algorithm], self.frame)
        except Exception:  # noqa: BLE001 - the fusion layer is optional here: fall back to identity
            return None

    def _apply(self, name: str) -> None:
        if name in nxp.ALGORITHM_COMMANDS:
            if name != self.algorithm:
                self.algorithm = name
                self._estimator = self._make_estimator()
        elif name[:-1] in self.enabled and name[-1] in "+-":
            self.enabled[name[:-1]] = name[-1] == "+"
        elif name == "RST":
            self.resets += 1
            self._reset_state()
            self._capture = None
            self._pending_accel_cal = 12
        elif name.startswith("PA") and name[2:].isdigit():
            self._capture = (int(name[2:]), math.nan, [])

    def _fuse(self, sample: Sample):
        if self._estimator is None:
            return None
        try:
            return self._estimator.update(sample)
        except Exception:  # noqa: BLE001 - a fusion bug must not stop the stream
            self._estimator = None
            return None

    def _due(self, t_s: float) -> bool:
        rate = self.rate_hz
        if rate is None and self._last_t_s is not None and t_s > self._last_t_s:
            rate = 1.0 / (t_s - self._last_t_s)
        self._last_t_s = t_s
        if rate is None or rate <= self.params.max_packet_hz:
            return True
        # V7's fractional accumulator (resolution 1000 per packet).
        self._throttle += 1000.0 * self.params.max_packet_hz / rate
        if self._throttle >= 1000.0:
            self._throttle -= 1000.0
            return True
        return False

    def _capture_step(self, reading: SimReading) -> None:
        loc, t0, acc = self._capture  # type: ignore[misc]
        if math.isnan(t0):
            t0 = reading.t_s
        acc.append(reading.accel_g)
        self._capture = (loc, t0, acc)
        if reading.t_s - t0 >= 2.0:  # ACCEL_CAL_AVERAGING_SECS
            mean = np.mean(np.array(acc), axis=0)
            self._stored[loc] = (float(mean[0]), float(mean[1]), float(mean[2]))
            self._capture = None
            self._pending_accel_cal = loc

    def _bin(self, counts, mag_raw_ut: np.ndarray) -> None:
        # Bins by direction from the running centre of the raw field (near V once the board has turned),
        # so a tumbling board fills the buffer before any calibration exists.
        size_x, size_y = nxp.MAGBUFF_V7
        self._centre += (mag_raw_ut - self._centre) * (1.0 if self._n_binned == 0 else 0.01)
        self._n_binned += 1
        d = mag_raw_ut - (self._v if self._fitted else self._centre)
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            return
        i = int((math.atan2(d[1], d[0]) + math.pi) / (2 * math.pi) * size_x) % size_x
        j = min(size_y - 1, int((d[2] / n + 1.0) / 2.0 * size_y))
        self._buffer[j * size_x + i] = tuple(int(c) for c in counts)  # type: ignore[assignment]

    def _fit(self) -> None:
        # 4-element (hard iron + field) least squares: |m|² = 2 m·V + (B² − |V|²).
        pts = np.array(list(self._buffer.values()), dtype=float) / 10.0
        if len(pts) < self.params.min_fit_points:
            return
        a = np.column_stack((2 * pts, np.ones(len(pts))))
        b = np.sum(pts * pts, axis=1)
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        v = sol[:3]
        b2 = sol[3] + float(v @ v)
        if not (b2 > 0 and math.isfinite(b2)):
            return
        r = np.sum((pts - v) ** 2, axis=1) - b2
        self._v, self._b_ut, self._fitted = v, math.sqrt(b2), True
        self._fit_error_pct = 100.0 * math.sqrt(float(np.mean(r * r))) / (2.0 * b2)

    # ------------------------------------------------------------------------------------------
    def _next(self) -> int:
        n = self._packet_number
        self._packet_number = (n + 1) & 0xFF
        return n

    def _iteration(self, reading: SimReading, mag_cal: np.ndarray, orientation) -> bytes:
        ts = reading.t_us & 0xFFFFFFFF
        acc_d, mag_d, gyr_d = nxp.device_from_board(self.frame, reading.accel_g, tuple(mag_cal), reading.gyro_dps)
        uses = {"Q3": "a", "Q3M": "m", "Q3G": "g", "Q6MA": "am", "Q6AG": "ag", "Q9": "amg"}[self.algorithm]
        k = nxp.clip_int16
        acc_c = tuple(k(round(v * 8192)) for v in acc_d) if "a" in uses else (0, 0, 0)
        mag_c = tuple(k(round(v * 10)) for v in mag_d) if "m" in uses else (0, 0, 0)
        gyr_c = tuple(k(round(v * 20)) for v in gyr_d) if "g" in uses else (0, 0, 0)
        if orientation is not None:
            q = orientation.quat_wxyz
            q_c = tuple(k(c * 30000) for c in q)  # truncation, like the (int16) cast
            roll, pitch, compass = orientation.roll_deg, orientation.pitch_deg, orientation.compass_deg
            offset = orientation.gyro_offset_dps
        else:
            q_c, roll, pitch, compass, offset = _IDENTITY_COUNTS, 0.0, 0.0, 0.0, None
        if self.algorithm == "Q3":
            compass = 0.0
        flags = nxp.flags_byte(self.algorithm, self.frame)
        board = nxp.board_byte(self.params.board_id, self.params.shield_id)
        out = [nxp.encode_main(self._next(), ts, acc_c, mag_c, gyr_c, q_c, flags, board)]
        if self.enabled["DB"]:
            out.append(nxp.encode_debug(self._next(), self.params.firmware_build, 1000))
        if self.enabled["VG"]:
            w = np.array(gyr_d, dtype=float)
            if offset is not None:
                w = w - np.array(nxp.device_from_board(self.frame, (0, 0, 0), (0, 0, 0), tuple(offset))[2])
            out.append(nxp.encode_angular_rate(self._next(), ts, tuple(k(round(c * 20)) for c in w)))
        if self.enabled["RPC"]:
            out.append(nxp.encode_angles(self._next(), ts, k(round(roll * 10)), k(round(pitch * 10)),
                                         k(round(compass * 10))))
        if self.enabled["ALT"] and reading.pressure_pa is not None:
            alt_mm = int(round(_altitude_m(reading.pressure_pa) * 1000))
            temp = k(round((reading.temperature_c or 0.0) * 100))
            out.append(nxp.encode_altitude(self._next(), ts, alt_mm, temp))
        out.append(self._mag_packet())
        if self.algorithm in ("Q6AG", "Q9"):
            words = [0] * 22
            if offset is not None:
                offset_d = nxp.device_from_board(self.frame, (0, 0, 0), (0, 0, 0), tuple(offset))[2]
                words[12:15] = [k(round(c * 1000)) for c in offset_d]
            out.append(nxp.encode_kalman_v7(self._next(), words))
        if self._pending_accel_cal is not None:
            out.append(self._accel_cal_packet())
        self._since_fit += 1
        if self._since_fit >= self.params.calibrate_every:
            self._since_fit = 0
            self._fit()
        return b"".join(out)

    def _mag_packet(self) -> bytes:
        var_id = self._mag_id
        self._mag_id = (self._mag_id + 1) % (nxp.MAG_ID_FIRST_BUFFER + self._n_bins)
        k = nxp.clip_int16
        if var_id == 0:
            values = (0, 0, k(round(self._inclination_deg * 10)))
        elif var_id == 1:
            values = tuple(k(round(c * 10)) for c in self._v)
        elif var_id == 2:
            values = tuple(k(round(self._inv_w[i, i] * 1000)) for i in range(3))
        elif var_id == 3:
            w = self._inv_w
            values = (k(round(w[0, 1] * 1000)), k(round(w[0, 2] * 1000)), k(round(w[1, 2] * 1000)))
        elif var_id < nxp.MAG_ID_FIRST_BUFFER:
            values = (0, 0, 0)
        else:
            entry = self._buffer.get(var_id - nxp.MAG_ID_FIRST_BUFFER)
            values = entry if entry is not None else (0, 0, 0)
            if entry is None:
                var_id = -var_id
        fit = 32767 if self._fit_error_pct > 327.67 else int(round(self._fit_error_pct * 100))
        return nxp.encode_mag_v7(self._next(), len(self._buffer), fit, k(round(self._b_ut * 10)), var_id, values)

    def _accel_cal_packet(self) -> bytes:
        loc = self._pending_accel_cal if self._pending_accel_cal is not None else 12
        self._pending_accel_cal = None
        stored = self._stored.get(loc, (0.0, 0.0, 0.0)) if loc < 12 else (0.0, 0.0, 0.0)
        stored = nxp.device_from_board(self.frame, stored, (0, 0, 0), (0, 0, 0))[0]
        k = nxp.clip_int16
        words = [k(round(c * 8192)) for c in stored] + [0] * 9 + [10000, 10000, 10000] + [0] * 6
        return nxp.encode_accel_cal(self._next(), loc, words)

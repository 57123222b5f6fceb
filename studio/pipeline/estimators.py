"""The estimator bank: every fusion algorithm, built for one frame, run on each calibrated sample."""

from __future__ import annotations

from collections import deque
from typing import Any, Callable

from studio import fusion
from studio.calibration.live_pass import RELOCK_HARD_IRON_UT, relock_needed  # noqa: F401 (the pipeline's name)
from studio.samples import BoardInfo, Orientation, Sample

BOARD_FUSION = "board"
"""The name under which a board's own on-board fusion (Sample.quat_wxyz) appears among the orientations."""



NXP_BACKLOG_SAMPLES = 120_000
"""Samples kept for NXP's algorithms while their kernels compile (10 min at 200 Hz): fed to them when they
join, in a few tens of ms at the kernels' rate; a longer compile starts them at the oldest kept sample."""


class EstimatorBank:
    """One estimator per algorithm of `fusion.LIVE_ALGORITHMS`, in one frame (used on the reader thread only).
    NXP's six share one data path and magnetic calibration (`NxpV7Set`): six cost about one.

    nxp_ready(): whether NXP's numba kernels are compiled (the pipeline compiles them off the reader
    thread: `Pipeline._compile_kernels`); until then NXP's algorithms give nothing and the others run, so
    the first pose does not wait for a compile. The samples they missed are kept (at most
    NXP_BACKLOG_SAMPLES) and fed to them when they join, so they run from power-on, as NXP's firmware would.
    """

    def __init__(self, frame: str, nxp_ready: Callable[[], bool] = lambda: True) -> None:
        self.estimators: dict[str, Any] = {}
        self._nxp_ready = nxp_ready
        self._nxp_joined = False
        self._nxp_backlog: deque[tuple[Sample, Sample, Any]] = deque(maxlen=NXP_BACKLOG_SAMPLES)
        self.build(frame)

    @property
    def nxp_compiling(self) -> bool:
        """True while NXP's algorithms wait for their kernels (they give no pose until they join)."""
        return not self._nxp_joined and not self._nxp_ready()

    @property
    def names(self) -> tuple[str, ...]:
        return (*self.nxp.estimators, *self.estimators)

    def build(self, frame: str) -> None:
        """Fresh estimators for `frame`."""
        from studio.fusion.nxp_v7.stream import NxpV7Set  # numba's import waits until a bank is built

        self.nxp = NxpV7Set(fusion.canonical_frame(frame), tuple(fusion.NXP_ALGORITHMS))
        """NXP's algorithms (the first of `names`, as in LIVE_ALGORITHMS)."""
        self.estimators = {name: fusion.make_estimator(name, frame) for name in fusion.LIVE_ALGORITHMS
                           if name not in fusion.NXP_ALGORITHMS}
        self._fusion_hard_iron_ut: tuple[float, float, float] | None = None
        """Hard iron of the magnetic calibration the estimators last locked to (None: raw readings)."""

    def reset(self) -> None:
        self.nxp.reset()
        self._nxp_backlog.clear()
        for estimator in self.estimators.values():
            estimator.reset()
        self._fusion_hard_iron_ut = None

    def magnetic_calibration_moved(self, mag: Any) -> bool:
        """True when the magnetic calibration in use (`mag`, a MagCalibration or None) appears, goes, or
        moves its hard iron by more than MotionCal's 0.8 µT: the moments the fusion must re-lock to the
        field it now sees."""
        moved, self._fusion_hard_iron_ut = relock_needed(mag, self._fusion_hard_iron_ut)
        return moved

    def update(self, sample: Sample, raw: Sample, board: BoardInfo | None, relock: bool,
               magnetic: Any = None) -> dict[str, Orientation]:
        """Every estimator's orientation after the calibrated `sample` (those with none yet are left out),
        and the board's own (BOARD_FUSION) when the raw sample carries one. relock: the magnetic
        calibration changed (`magnetic_calibration_moved`); magnetic: the calibration in use (NXP's
        algorithms take it as NXP's stored calibration and read the raw field)."""
        orientations = self._nxp_update(sample, raw, magnetic)  # NXP's take no relock: NXP never re-locks
        for name, estimator in self.estimators.items():
            if relock:
                estimator.magnetic_calibration_changed()
            result = estimator.update_live(sample, raw, magnetic)
            if result is not None:
                orientations[name] = result
        if raw.quat_wxyz is not None:
            orientations[BOARD_FUSION] = board_orientation(raw, board)
        return orientations

    def _nxp_update(self, sample: Sample, raw: Sample, magnetic: Any) -> dict[str, Orientation]:
        if not self._nxp_joined:
            if not self._nxp_ready():
                self._nxp_backlog.append((sample, raw, magnetic))
                return {}
            self._nxp_joined = True
            for missed in self._nxp_backlog:  # from power-on: what NXP's firmware would have fused
                self.nxp.update_live(*missed)
            self._nxp_backlog.clear()
        return self.nxp.update_live(sample, raw, magnetic)


def board_orientation(sample: Sample, board: BoardInfo | None) -> Orientation:
    """The board's own quaternion as an Orientation in the frame the board states (NED when it says none)."""
    from studio.fusion.frames import angles_from_quat, check_frame

    try:
        frame = check_frame(board.frame) if board is not None and board.frame else "NED"
    except ValueError:
        frame = "NED"
    roll, pitch, yaw, compass = angles_from_quat(frame, sample.quat_wxyz)
    return Orientation(sample.t_s, BOARD_FUSION, frame, sample.quat_wxyz, roll, pitch, yaw, compass)

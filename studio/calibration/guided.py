"""The guided 12-position accelerometer calibration: a state machine that asks for each pose in turn.

Like NXP's PA00-PA11 (each command averages the accelerometer for 2 s and stores it as orientation
0-11), but the studio does the averaging itself from the samples it gets, on any board:

1. it shows the current pose's plain-language instruction and the expected reading;
2. it waits until the board is still (`PoseParams` thresholds) for `settle_s`;
3. it checks that the still board matches the expected face (within `max_pose_error_deg`);
4. it averages for `averaging_s`, restarting if the board moves;
5. it stores the mean, refits (from 4 poses on) and moves to the next pose not yet captured.

The order gives a fit early: the first 4 poses (flat, +X up, +Y up, upside down) already fix the
4-element model, the first 6 the 7-element one, the first 9 the 10-element one.

Pose 0 is flat, component side up: it is the R0 flat reference. For NXP boards the UI can also send
`pose.nxp_command` ("PA00"...) and show the board's own type-8 result; `record_external` lets it
mirror a board-averaged pose here.

Board axes are the board's own (x, y on the board, z out of the component side). "The +X edge" is the
edge that +X points towards. `expected_up` is the unit vector the accelerometer reads at rest (+1 g
on the axis pointing up); gravity itself points the other way (`gravity_board`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from studio.calibration.accel import AccelFit, AccelFitParams, calibrate_poses
from studio.calibration.poses import PoseParams, StillnessDetector
from studio.samples import Sample, Vec3

_S = 2 ** -0.5


@dataclass(frozen=True)
class GuidedPose:
    """One pose of the guided capture."""

    index: int
    name: str
    instruction: str
    expected_up: Vec3
    """Unit vector, board axes: what the accelerometer reads at rest in this pose, in g."""

    @property
    def gravity_board(self) -> Vec3:
        """The direction of gravity in board axes (opposite to the reading)."""
        return (-self.expected_up[0], -self.expected_up[1], -self.expected_up[2])

    @property
    def nxp_command(self) -> str:
        """The NXP Sensor Fusion command that makes a V7 board average and store this pose."""
        return f"PA{self.index:02d}"


GUIDED_POSES: tuple[GuidedPose, ...] = (
    GuidedPose(0, "flat", "Lay the board flat on the table, component side up. This is the flat reference.", (0.0, 0.0, 1.0)),
    GuidedPose(1, "+X up", "Stand it on its -X edge, so that +X points straight up.", (1.0, 0.0, 0.0)),
    GuidedPose(2, "+Y up", "Stand it on its -Y edge, so that +Y points straight up.", (0.0, 1.0, 0.0)),
    GuidedPose(3, "upside down", "Turn it over: flat on the table, component side down.", (0.0, 0.0, -1.0)),
    GuidedPose(4, "-X up", "Stand it on its +X edge, so that +X points straight down.", (-1.0, 0.0, 0.0)),
    GuidedPose(5, "-Y up", "Stand it on its +Y edge, so that +Y points straight down.", (0.0, -1.0, 0.0)),
    GuidedPose(6, "+X raised 45°", "Component side up, prop the +X edge up at 45° (a wedge or a book).", (_S, 0.0, _S)),
    GuidedPose(7, "+Y raised 45°", "Component side up, prop the +Y edge up at 45°.", (0.0, _S, _S)),
    GuidedPose(8, "+X+Y corner raised 45°",
               "Component side up, prop the corner between the +X and +Y edges up, so the board slopes down "
               "along its diagonal at 45°.", (0.5, 0.5, _S)),
    GuidedPose(9, "-X raised 45°", "Component side up, prop the -X edge up at 45°.", (-_S, 0.0, _S)),
    GuidedPose(10, "-Y raised 45°", "Component side up, prop the -Y edge up at 45°.", (0.0, -_S, _S)),
    GuidedPose(11, "upside down, +X-Y corner raised 45°",
               "Component side down, prop the corner between the +X and -Y edges up, so the board slopes along "
               "its diagonal at 45°.", (0.5, -0.5, -_S)),
)


@dataclass(frozen=True)
class GuidedParams:
    """Timing and matching for the guided capture."""

    stillness: PoseParams = field(default_factory=PoseParams)
    """Stillness thresholds (window, accelerometer and gyro std)."""
    settle_s: float = 0.5
    """The board must be still this long before averaging starts, s (default 0.5). Longer: fewer
    averages spoiled by a hand leaving the board."""
    averaging_s: float = 2.0
    """Averaging time per pose, s (default 2.0, NXP's ACCEL_CAL_AVERAGING_SECS). Longer: less noise."""
    max_pose_error_deg: float = 15.0
    """Largest angle between the still reading and the expected face, degrees (default 15). The closest
    two poses are 31° apart; raise it only for boards mounted at a tilt in their case."""
    fit: AccelFitParams = field(default_factory=AccelFitParams)
    """Model choice and acceptance of the fit made after each capture (flat pose 0)."""


class Phase(str, Enum):
    WAITING = "waiting"
    """Waiting for the board to be put in the current pose and held still."""
    SETTLING = "settling"
    """Still in the right pose; waiting `settle_s` before averaging."""
    AVERAGING = "averaging"
    WRONG_POSE = "wrong_pose"
    """Still, but not in the pose asked for."""
    DONE = "done"
    """Every pose captured (more can still be redone with `go_to`)."""

    @property
    def words(self) -> str:
        """The phase as a user reads it (the value is a token for code and JSON, never for a page)."""
        return PHASE_WORDS[self]


PHASE_WORDS: dict[Phase, str] = {
    Phase.WAITING: "Put the board in this pose and hold it still",
    Phase.SETTLING: "Right pose, hold still",
    Phase.AVERAGING: "Measuring, hold still",
    Phase.WRONG_POSE: "Not the pose asked for",
    Phase.DONE: "All poses captured",
}


@dataclass(frozen=True)
class GuidedState:
    """A snapshot of the capture for the UI."""

    phase: Phase
    step: int | None
    """Index of the pose being asked for (None when done)."""
    pose: GuidedPose | None
    captured: tuple[bool, ...]
    progress: float
    """Fraction of the current averaging done, 0-1."""
    message: str
    """What to tell the user now, in plain language."""
    fit: AccelFit | None
    """The latest fit over the captured poses (None before 4)."""
    angle_to_expected_deg: float | None = None
    """Angle between the current still reading and the expected face."""


def closest_pose(accel_g: Vec3, poses: tuple[GuidedPose, ...] = GUIDED_POSES) -> tuple[GuidedPose, float]:
    """The pose whose expected reading is nearest in direction to `accel_g`, and the angle to it (deg)."""
    best, best_angle = poses[0], math.inf
    for p in poses:
        ang = _angle_deg(accel_g, p.expected_up)
        if ang < best_angle:
            best, best_angle = p, ang
    return best, best_angle


def _angle_deg(a: Vec3, b: Vec3) -> float:
    na = math.sqrt(sum(c * c for c in a))
    nb = math.sqrt(sum(c * c for c in b))
    if na == 0 or nb == 0 or not math.isfinite(na):
        return math.inf
    cos = sum(x * y for x, y in zip(a, b)) / (na * nb)
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


class GuidedCapture:
    """The guided 12-position capture. Feed it samples (raw accelerometer, g); read `state` for the UI.

    Not thread-safe: the pipeline's reader thread owns it.
    """

    def __init__(self, params: GuidedParams = GuidedParams(), poses: tuple[GuidedPose, ...] = GUIDED_POSES):
        if not poses:
            raise ValueError("a guided capture needs at least one pose")
        self.params = params
        self.poses = poses
        self._still = StillnessDetector(params.stillness)
        self.reset()

    # -- control -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forgets every capture and starts again at pose 0."""
        self._means: dict[int, Vec3] = {}
        self._step: int | None = 0
        self._fit: AccelFit | None = None
        self._still.reset()
        self._restart(Phase.WAITING, self._ask(0))

    def go_to(self, index: int) -> GuidedState:
        """Asks for pose `index` next (to redo it, or to take the poses in another order)."""
        if not 0 <= index < len(self.poses):
            raise ValueError(f"no pose {index}: 0-{len(self.poses) - 1}")
        self._step = index
        self._restart(Phase.WAITING, self._ask(index))
        return self.state

    def skip(self) -> GuidedState:
        """Moves on to the next pose not yet captured, leaving the current one empty."""
        if self._step is not None:
            self._step = self._next_missing(after=self._step, include_current=False)
        self._restart(Phase.WAITING if self._step is not None else Phase.DONE,
                      self._ask(self._step) if self._step is not None else "")
        return self.state

    def record_external(self, index: int, mean_g: Vec3) -> GuidedState:
        """Stores a pose averaged elsewhere (e.g. an NXP board's type-8 fGsStored) and refits."""
        if not 0 <= index < len(self.poses):
            raise ValueError(f"no pose {index}: 0-{len(self.poses) - 1}")
        self._store(index, mean_g)
        return self.state

    # -- results -------------------------------------------------------------------------------

    @property
    def captured_means(self) -> dict[int, Vec3]:
        """Pose index → averaged raw reading (g)."""
        return dict(self._means)

    def result(self) -> AccelFit:
        """The calibration over the captured poses (a rejection with reasons before 4)."""
        idx = sorted(self._means)
        return calibrate_poses(
            np.array([self._means[i] for i in idx], dtype=float).reshape(-1, 3), self.params.fit, indices=idx
        )

    @property
    def state(self) -> GuidedState:
        pose = self.poses[self._step] if self._step is not None else None
        return GuidedState(
            phase=self._phase,
            step=self._step,
            pose=pose,
            captured=tuple(i in self._means for i in range(len(self.poses))),
            progress=self._progress(),
            message=self._message,
            fit=self._fit,
            angle_to_expected_deg=self._angle,
        )

    # -- the machine ---------------------------------------------------------------------------

    def add(self, sample: Sample) -> GuidedState:
        """Feeds one sample; returns the new state."""
        st = self._still.add(sample)
        if sample.t_s is not None and math.isfinite(sample.t_s):
            self._t = float(sample.t_s)
        else:
            self._t += 1.0 / self.params.stillness.rate_hz
        if self._phase == Phase.DONE or self._step is None:
            return self.state
        pose = self.poses[self._step]
        if not st.still or st.accel_mean_g is None:
            if self._phase == Phase.AVERAGING:
                self._restart(Phase.WAITING, f"The board moved ({st.reason}). Hold it still. {pose.instruction}")
            elif self._phase in (Phase.SETTLING, Phase.WRONG_POSE):
                self._restart(Phase.WAITING, self._ask(self._step))
            return self.state
        self._angle = _angle_deg(st.accel_mean_g, pose.expected_up)
        if self._angle > self.params.max_pose_error_deg:
            if self._phase != Phase.WRONG_POSE:
                near, near_angle = closest_pose(st.accel_mean_g, self.poses)
                if near.index in self._means and near_angle <= self.params.max_pose_error_deg:
                    seen = f"The board is still in the \"{near.name}\" pose, which is done."
                elif near_angle <= self.params.max_pose_error_deg:
                    seen = (f"The board is in the \"{near.name}\" pose (pose {near.index + 1}), "
                            f"{self._angle:.0f}° away from this one.")
                else:
                    seen = f"The board is {self._angle:.0f}° away from this pose."
                self._restart(Phase.WRONG_POSE, f"{seen} Next: {pose.instruction}")
            return self.state
        if self._phase in (Phase.WAITING, Phase.WRONG_POSE):
            self._restart(Phase.SETTLING, f"Good: \"{pose.name}\". Keep it still.")
            self._settle_t0 = self._t
        if self._phase == Phase.SETTLING:
            if self._t - self._settle_t0 < self.params.settle_s:
                return self.state
            self._phase = Phase.AVERAGING
            self._message = f"Measuring \"{pose.name}\": keep it still."
            self._avg_t0 = self._t
            self._sum = np.zeros(3)
            self._avg_n = 0
        a = sample.accel_g
        assert a is not None  # a still verdict needs a finite reading
        self._sum += a
        self._avg_n += 1
        if self._t - self._avg_t0 >= self.params.averaging_s and self._avg_n >= 2:
            mean = tuple(float(v) for v in self._sum / self._avg_n)
            self._store(self._step, mean)  # type: ignore[arg-type]
        return self.state

    # -- internals -----------------------------------------------------------------------------

    def _progress(self) -> float:
        if self._phase != Phase.AVERAGING or self._avg_n == 0:
            return 0.0
        return max(0.0, min(1.0, (self._t - self._avg_t0) / self.params.averaging_s))

    def _restart(self, phase: Phase, message: str) -> None:
        self._phase = phase
        self._message = message
        self._sum = np.zeros(3)
        self._avg_n = 0
        self._avg_t0 = getattr(self, "_t", 0.0)
        self._settle_t0 = getattr(self, "_t", 0.0)
        if not hasattr(self, "_t"):
            self._t = 0.0
        if phase == Phase.WAITING:
            self._angle = None

    def _ask(self, index: int) -> str:
        p = self.poses[index]
        return f"Pose {index + 1} of {len(self.poses)} ({p.name}): {p.instruction}"

    def _next_missing(self, after: int, include_current: bool) -> int | None:
        n = len(self.poses)
        start = 0 if include_current else 1
        for k in range(start, n + 1):
            i = (after + k) % n
            if i not in self._means:
                return i
        return None

    def _store(self, index: int, mean: Vec3) -> None:
        self._means[index] = mean
        self._fit = self.result() if len(self._means) >= 4 else None
        done_name = self.poses[index].name
        self._step = self._next_missing(after=index, include_current=False)
        if self._step is None:
            self._restart(Phase.DONE, f"Captured \"{done_name}\". All {len(self.poses)} poses are done.")
        else:
            self._restart(Phase.WAITING, f"Captured \"{done_name}\". Next: {self._ask(self._step)}")

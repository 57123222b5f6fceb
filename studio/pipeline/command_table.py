"""The pipeline's commands: one frozen dataclass per command, and the translation from a named `Command`.

The page and the CLI post `Command(name, args)` (plain values, as a page sends them) or one of the typed
commands; the reader thread turns the first into the second (`typed_command`) and runs the one handler
registered for its type. An unknown name, or arguments that are not what the command takes, are refused
there, on the reader thread, as a failed command: a notice, and streaming goes on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar, Mapping

from studio.calibration.earthfield import ExpectedField, expected_field_from_args
from studio.transports.base import TransportError


@dataclass(frozen=True, slots=True)
class Command:
    """A request from the page or the CLI by name, executed on the reader thread."""

    name: str
    args: Mapping[str, Any] = field(default_factory=dict)


class TypedCommand:
    """What every typed command has: its name, as `Command` spells it (for titles and logs)."""

    __slots__ = ()
    name: ClassVar[str]

    @classmethod
    def from_args(cls, args: Mapping[str, Any]) -> "TypedCommand":
        """The command from a `Command`'s arguments; those without arguments ignore them."""
        return cls()


@dataclass(frozen=True, slots=True)
class SelectAlgorithm(TypedCommand):
    name: ClassVar[str] = "select_algorithm"
    algorithm: str
    """An estimator's name (or alias), or BOARD_FUSION."""

    @classmethod
    def from_args(cls, args):
        return cls(str(args["name"]))


@dataclass(frozen=True, slots=True)
class SelectFrame(TypedCommand):
    name: ClassVar[str] = "select_frame"
    frame: str

    @classmethod
    def from_args(cls, args):
        return cls(str(args["frame"]))


@dataclass(frozen=True, slots=True)
class Connect(TypedCommand):
    name: ClassVar[str] = "connect"
    url: str
    dialect: str | None = None

    @classmethod
    def from_args(cls, args):
        return cls(str(args["url"]), args.get("dialect"))


@dataclass(frozen=True, slots=True)
class Disconnect(TypedCommand):
    name: ClassVar[str] = "disconnect"


@dataclass(frozen=True, slots=True)
class Write(TypedCommand):
    """Bytes to send to the board as they are."""

    name: ClassVar[str] = "write"
    data: bytes

    @classmethod
    def from_args(cls, args):
        return cls(bytes(args["data"]))


class Step(Enum):
    """The calibration steps that go straight to a CalibrationSession method, by their command names."""

    MAG_START = "mag_start"
    MAG_STOP = "mag_stop"
    MAG_RESET = "mag_reset"
    MAG_ACCEPT = "mag_accept"
    MAG_SAVE = "mag_save"
    ACCEL_START = "accel_start"
    ACCEL_SKIP = "accel_skip"
    ACCEL_CANCEL = "accel_cancel"
    ACCEL_ACCEPT = "accel_accept"
    GYRO_START = "gyro_start"
    GYRO_ACCEPT = "gyro_accept"

    @property
    def session_method(self) -> str:
        """The CalibrationSession method the step calls."""
        return _SESSION_METHODS.get(self.value, self.value)

    @property
    def saved_notice(self) -> str | None:
        """For a step that writes a file: the notice saying where ({path})."""
        return _SAVED_NOTICES.get(self.value)


_SESSION_METHODS = {"mag_start": "start", "mag_stop": "stop", "mag_reset": "reset", "mag_accept": "accept",
                    "mag_save": "save"}
"""Steps whose CalibrationSession method is not named as the step (the accelerometer and gyro ones are)."""
_SAVED_NOTICES = {
    "mag_save": "Calibration saved to {path}",
    "accel_accept": "Accelerometer calibration saved to {path}",
    "gyro_accept": "Gyro offset saved to {path}",
}


@dataclass(frozen=True, slots=True)
class CalibrationStep(TypedCommand):
    """A step of the magnetic, accelerometer or gyro calibration (`Step`); its name is the step's."""

    step: Step

    @property
    def name(self) -> str:
        return self.step.value


@dataclass(frozen=True, slots=True)
class MagUseAnyway(TypedCommand):
    """Keep the magnetic calibration in use although the live check says it does not fit."""

    name: ClassVar[str] = "mag_use_anyway"


@dataclass(frozen=True, slots=True)
class SetExpectedField(TypedCommand):
    name: ClassVar[str] = "mag_expected"
    expected: ExpectedField | None
    """None clears it."""

    @classmethod
    def from_args(cls, args):
        return cls(expected_field_from_args(args))  # ValueError in plain words


@dataclass(frozen=True, slots=True)
class BoardCapture(TypedCommand):
    """Ask an NXP board to capture the accelerometer pose itself."""

    name: ClassVar[str] = "accel_board_capture"


@dataclass(frozen=True, slots=True)
class SendCalibration(TypedCommand):
    """Send the magnetic calibration in use to the board."""

    name: ClassVar[str] = "mag_send"


@dataclass(frozen=True, slots=True)
class PageConnected(TypedCommand):
    """A page connected: a replay waiting for one starts."""

    name: ClassVar[str] = "replay_page_connected"


@dataclass(frozen=True, slots=True)
class PauseReplay(TypedCommand):
    name: ClassVar[str] = "replay_pause"


@dataclass(frozen=True, slots=True)
class PlayReplay(TypedCommand):
    name: ClassVar[str] = "replay_play"


@dataclass(frozen=True, slots=True)
class ReplaySpeed(TypedCommand):
    name: ClassVar[str] = "replay_speed"
    speed: float | None
    """Times real time; None: as fast as it goes ("max")."""

    @classmethod
    def from_args(cls, args):
        speed = args.get("speed")
        return cls(None if speed in (None, "max") else float(speed))


@dataclass(frozen=True, slots=True)
class Seek(TypedCommand):
    """Move the replay to `at_s` (s into the recording) or, when that is None, to `fraction` of it."""

    name: ClassVar[str] = "replay_seek"
    at_s: float | None = None
    fraction: float | None = None

    @classmethod
    def from_args(cls, args):
        if "at_s" in args:
            return cls(at_s=float(args["at_s"]))
        return cls(fraction=float(args["fraction"]))


@dataclass(frozen=True, slots=True)
class OpenReplay(TypedCommand):
    """Replay a file of the recordings folder, by its name, in place of the current source."""

    name: ClassVar[str] = "replay_open"
    file_name: str

    @classmethod
    def from_args(cls, args):
        return cls(str(args.get("name", "")))


@dataclass(frozen=True, slots=True)
class StartRecording(TypedCommand):
    name: ClassVar[str] = "record_start"
    file_name: str
    """A plain file name in the recordings folder ("": one from the time)."""
    note: str = ""

    @classmethod
    def from_args(cls, args):
        return cls(str(args.get("name", "")), str(args.get("note", "")))


@dataclass(frozen=True, slots=True)
class StopRecording(TypedCommand):
    name: ClassVar[str] = "record_stop"


@dataclass(frozen=True, slots=True)
class AddMarker(TypedCommand):
    name: ClassVar[str] = "record_mark"
    text: str = ""

    @classmethod
    def from_args(cls, args):
        return cls(str(args.get("text", "")))


@dataclass(frozen=True, slots=True)
class UseOtherBoardCalibration(TypedCommand):
    """Use the magnetic calibration stored for another board (one offered as fitting this one)."""

    name: ClassVar[str] = "mag_use_other"
    board_key: str

    @classmethod
    def from_args(cls, args):
        return cls(str(args["name"]))  # the board key, named as `replay_open` names its file


COMMAND_TYPES: dict[str, type[TypedCommand]] = {
    **{cls.name: cls for cls in (
        SelectAlgorithm, SelectFrame, Connect, Disconnect, Write, MagUseAnyway, SetExpectedField, BoardCapture,
        SendCalibration, PageConnected, PauseReplay, PlayReplay, ReplaySpeed, Seek, OpenReplay,
        StartRecording, StopRecording, AddMarker, UseOtherBoardCalibration)},
    **{step.value: CalibrationStep for step in Step},
}
"""The typed command of each name a `Command` may give."""


def typed_command(command: Command | TypedCommand) -> TypedCommand:
    """The typed command a `Command` names; ValueError for an unknown name, KeyError/ValueError/TypeError
    for arguments the command does not take."""
    if isinstance(command, TypedCommand):
        return command
    cls = COMMAND_TYPES.get(command.name)
    if cls is None:
        raise ValueError(f"unknown command {command.name!r}")
    if cls is CalibrationStep:
        return CalibrationStep(Step(command.name))
    return cls.from_args(command.args)


EXPECTED_ERRORS = (ValueError, TransportError, OSError)
"""Command failures that are the user's situation, not a bug: logged as a warning, without a traceback."""

COMMAND_TITLES = {
    "select_algorithm": "switch the fusion algorithm", "select_frame": "switch the frame",
    "connect": "connect", "disconnect": "disconnect",
    "mag_start": "start the magnetic calibration", "mag_stop": "stop the magnetic calibration",
    "mag_reset": "reset the magnetic calibration", "mag_accept": "accept the magnetic calibration",
    "mag_save": "save the calibration", "mag_send": "send the calibration to the board",
    "mag_expected": "set the expected magnetic field",
    "mag_use_anyway": "use the calibration anyway",
    "mag_use_other": "use the other board's calibration",
    "accel_start": "start the accelerometer capture", "accel_skip": "skip the pose",
    "accel_cancel": "cancel the accelerometer capture", "accel_accept": "save the accelerometer calibration",
    "accel_board_capture": "capture the pose on the board",
    "gyro_start": "start the gyro offset measurement", "gyro_accept": "save the gyro offset",
    "replay_pause": "pause the replay", "replay_play": "play the replay", "replay_speed": "change the replay speed",
    "replay_seek": "move in the replay", "replay_open": "open the recording",
    "replay_page_connected": "start the replay",
    "record_start": "start the recording", "record_stop": "stop the recording", "record_mark": "add the marker",
    "write": "write to the board",
}
"""What each command does, in words that fit "Could not …"."""


def command_title(name: str) -> str:
    """The command in human terms, as in "Could not <title>"."""
    return COMMAND_TITLES.get(name, f"run the command {name!r}")

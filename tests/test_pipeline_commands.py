"""The pipeline's command table: a typed command per name, each with its handler, and the translation."""

import dataclasses

import pytest

from studio.pipeline import COMMAND_TITLES, COMMAND_TYPES, Command, Pipeline, typed_command
from studio.pipeline import command_table as ct
from tests.test_pipeline import ScriptedDevice, _samples, _wait


def test_every_command_has_a_title_and_every_title_a_command():
    assert set(COMMAND_TYPES) == set(COMMAND_TITLES)
    assert all(typed_command(Command(name, {"name": "", "frame": "", "url": "", "data": b"", "fraction": 0.0}))
               .name == name for name in COMMAND_TYPES)


def test_every_calibration_step_names_a_session_method():
    from studio.calibration.session import CalibrationSession

    assert {step.value for step in ct.Step} <= set(COMMAND_TYPES)
    assert all(callable(getattr(CalibrationSession, step.session_method, None)) for step in ct.Step)
    assert ct.CalibrationStep(ct.Step.MAG_SAVE).name == "mag_save"


def test_every_command_type_has_one_handler():
    handlers = Pipeline()._command_handlers()
    assert set(handlers) == set(COMMAND_TYPES.values())
    assert all(callable(handler) for handler in handlers.values())


@pytest.mark.parametrize("command, typed", [
    (Command("replay_seek", {"at_s": "2.5"}), ct.Seek(at_s=2.5)),
    (Command("replay_seek", {"fraction": 0.25}), ct.Seek(fraction=0.25)),
    (Command("replay_speed", {"speed": "max"}), ct.ReplaySpeed(None)),
    (Command("replay_speed", {"speed": "2"}), ct.ReplaySpeed(2.0)),
    (Command("record_start", {"name": "walk", "note": "desk"}), ct.StartRecording("walk", "desk")),
    (Command("record_start"), ct.StartRecording("", "")),
    (Command("record_mark", {"text": "tap"}), ct.AddMarker("tap")),
    (Command("connect", {"url": "sim://", "dialect": "native"}), ct.Connect("sim://", "native")),
    (Command("write", {"data": [82, 83]}), ct.Write(b"RS")),
    (Command("select_algorithm", {"name": "vqf"}), ct.SelectAlgorithm("vqf")),
    (Command("mag_save"), ct.CalibrationStep(ct.Step.MAG_SAVE)),
    (Command("accel_skip"), ct.CalibrationStep(ct.Step.ACCEL_SKIP)),
    (Command("mag_expected", {}), ct.SetExpectedField(None)),
])
def test_a_named_command_becomes_its_typed_value(command, typed):
    assert typed_command(command) == typed
    assert typed_command(typed) is typed


def test_the_expected_field_is_parsed_into_its_value():
    typed = typed_command(Command("mag_expected", {"field_ut": 48.5}))
    assert isinstance(typed, ct.SetExpectedField) and typed.expected.field_ut == pytest.approx(48.5)


def test_unknown_names_and_missing_arguments_are_refused():
    with pytest.raises(ValueError, match="unknown command 'no_such'"):
        typed_command(Command("no_such"))
    with pytest.raises(KeyError):
        typed_command(Command("connect"))
    with pytest.raises(ValueError):
        typed_command(Command("replay_seek", {"fraction": "half"}))


def test_typed_commands_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ct.Seek(fraction=0.5).fraction = 0.7


def test_a_typed_command_posted_acts_as_its_named_one():
    device = ScriptedDevice([_samples(5)], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        pipe.post(ct.SelectFrame("Android"))
        assert _wait(lambda: pipe.snapshot().frame == "Android")
        pipe.post(ct.Write(b"RST "))
        assert _wait(lambda: device.written == [b"RST "])
        pipe.post(ct.SelectFrame("nonsense"))
        assert _wait(lambda: (pipe.snapshot().last_error or "").startswith("select_frame: unknown frame"))
        assert any(n.text.startswith("Could not switch the frame") for n in pipe.snapshot().notices)
    finally:
        pipe.stop()

"""Which board is this? The key its calibrations are stored under, and how that key was chosen.

Measured problem: every sim:// profile had the same id, so a calibration saved for `profile=phone`
(1000 µT of hard iron) was applied to every later simulated board. Boards that report no id of their own
are now keyed by their link: the simulator's profile and seed, the USB serial number, or the USB VID/PID and
port, in that order of preference after a board id that tells units apart.
"""

from __future__ import annotations

import re
import time

from studio.calibration import store
from studio.calibration.magcal import MagCalibrator
from studio.calibration.magnetic import MagCalibration
from studio.calibration.session import CalibrationSession
from studio.device import Device
from studio.pipeline import Pipeline, PipelineParams
from studio.samples import KEY_SOURCES, BoardInfo
from studio.simulator.board import BoardParams, sim_board_id
from studio.transports.base import TransportInfo
from tests.waiting import wait_until

SAFE = re.compile(r"^[A-Za-z0-9_-]+$")


def announced(url: str) -> tuple[BoardInfo, TransportInfo]:
    """The first BoardInfo a sim:// board sends in its dialect, and its link."""
    device = Device.open(url)
    try:
        for _ in range(200):
            for item in device.poll(0.05):
                if isinstance(item, BoardInfo):
                    return item, device.transport.info
        raise AssertionError(f"{url} never said who it is")
    finally:
        device.close()


def cal(v=(1.0, 2.0, 3.0), b=48.0) -> MagCalibration:
    return MagCalibration(model=4, hard_iron_ut=v, soft_iron_inv=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)),
                          field_ut=b, fit_error_pct=2.0)


# --- simulated boards -------------------------------------------------------------------------------------------

def test_simulated_boards_are_keyed_by_profile_and_seed_in_every_dialect():
    keys = {}
    for dialect in ("native", "nxp", "motioncal"):
        for profile, seed in (("tumble", 7), ("tumble", 8), ("phone", 7), ("still", 7)):
            board, link = announced(f"sim://?profile={profile}&seed={seed}&dialect={dialect}&speed=max")
            identity = board.identity(link)
            assert identity.source == "simulator profile and seed" and SAFE.match(identity.key)
            keys[(dialect, profile, seed)] = identity.key
    assert len(set(keys.values())) == len(keys), keys
    assert keys[("native", "tumble", 7)] == "native-SimBoard-tumble-seed7"
    assert keys[("nxp", "phone", 7)] == "nxp-SimBoard-phone-seed7"
    # what the wire alone says is the same for every profile of the NXP and MotionCal boards: the bug
    nxp_tumble, _ = announced("sim://?profile=tumble&seed=7&dialect=nxp&speed=max")
    nxp_phone, _ = announced("sim://?profile=phone&seed=1&dialect=nxp&speed=max")
    assert nxp_tumble.key == nxp_phone.key == "nxp-FRDM_K64F-5"


def test_a_second_board_on_the_same_rig_is_a_board_of_its_own():
    a, la = announced("sim://?seed=3&speed=max")
    b, lb = announced("sim://?seed=3&noise_seed=9&mount=30,0,5&speed=max")
    assert a.identity(la).key == "native-SimBoard-tumble-seed3"
    assert b.identity(lb).key == "native-SimBoard-tumble-seed3-noise9"


def test_the_simulated_native_hello_carries_an_id_of_its_own():
    """Over a pty bridge or in a recording there is no sim:// link: the Hello's board id must differ too."""
    board, _ = announced("sim://?profile=phone&seed=2&speed=max")
    assert board.board_id == sim_board_id(BoardParams(profile="phone", seed=2))
    ids = {sim_board_id(BoardParams(profile=p, seed=s)) for p in ("tumble", "phone", "still") for s in range(5)}
    assert len(ids) == 15
    # so its key from the board alone (no link) tells profiles and seeds apart as well
    other, _ = announced("sim://?profile=phone&seed=3&speed=max")
    assert board.identity(None).source == "board id" and board.identity(None).key != other.identity(None).key


def test_a_calibration_saved_for_the_phone_is_not_loaded_for_the_tumble(tmp_path):
    phone, phone_link = announced("sim://?profile=phone&seed=0&speed=max")
    tumble, tumble_link = announced("sim://?profile=tumble&seed=0&speed=max")
    first = CalibrationSession(store_dir=tmp_path)
    first.on_board(phone, phone_link)
    store.save_magnetic(first.board_key, cal(v=(610.0, -520.0, 590.0)), tmp_path)

    later = CalibrationSession(store_dir=tmp_path)
    later.on_board(tumble, tumble_link)
    assert later.magnetic is None and later.view().board_key == "native-SimBoard-tumble-seed0"
    again = CalibrationSession(store_dir=tmp_path)
    again.on_board(phone, phone_link)
    assert again.magnetic is not None and again.magnetic.hard_iron_ut == (610.0, -520.0, 590.0)


def test_an_old_shared_key_is_not_loaded_and_a_note_says_why(tmp_path):
    board, link = announced("sim://?profile=tumble&seed=0&dialect=nxp&speed=max")
    store.save_magnetic(board.key, cal(v=(610.0, -520.0, 590.0)), tmp_path)  # as earlier versions stored it
    session = CalibrationSession(store_dir=tmp_path)
    session.on_board(board, link)
    assert session.magnetic is None
    note = session.view().notes[-1]
    assert board.key in note and session.board_key in note and "not loaded" in note
    # with no link to tell boards apart, the board's own key is still the one used (and loaded)
    bare = CalibrationSession(store_dir=tmp_path)
    bare.on_board(board, None)
    assert bare.magnetic is not None and bare.board_key_source == "board name only"


def test_the_pipeline_keys_a_simulated_board_by_its_profile(tmp_path):
    def run(url):
        pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda u, d: Device.open(u, d))
        pipe.start(url)
        try:
            assert wait_until(lambda: pipe.snapshot().calibration.board_key is not None, 60)
            time.sleep(0.2)  # a stored calibration is loaded with the key: give it no excuse
            return pipe.snapshot().calibration
        finally:
            pipe.stop()

    phone = run("sim://?profile=phone&seed=4&speed=5")
    assert (phone.board_key, phone.board_key_source) == ("native-SimBoard-phone-seed4", "simulator profile and seed")
    store.save_magnetic(phone.board_key, cal(v=(610.0, -520.0, 590.0)), tmp_path)
    tumble = run("sim://?profile=tumble&seed=4&speed=5")
    assert tumble.board_key == "native-SimBoard-tumble-seed4" and tumble.magnetic is None
    assert run("sim://?profile=phone&seed=4&speed=5").magnetic.hard_iron_ut == (610.0, -520.0, 590.0)


# --- real links ---------------------------------------------------------------------------------------------------

MOTIONCAL = BoardInfo("motioncal", name="MotionCal-compatible board")


def serial_link(port="/dev/ttyACM0", vid=0x16C0, pid=0x0483, serial_number=None):
    return TransportInfo(url=f"serial://{port}?baud=115200", kind="serial", description=f"{port} @ 115200 baud",
                         vid=vid, pid=pid, serial_number=serial_number)


def test_a_board_without_an_id_is_keyed_by_its_usb_serial_number():
    a = MOTIONCAL.identity(serial_link(serial_number="1234560"))
    assert (a.key, a.source) == ("motioncal-usb-16c0_0483-sn-1234560", "USB serial number")
    # the same board in another port keeps its key; another board of the same kind does not share it
    assert MOTIONCAL.identity(serial_link("/dev/ttyACM3", serial_number="1234560")).key == a.key
    assert MOTIONCAL.identity(serial_link(serial_number="7654321")).key != a.key
    odd = MOTIONCAL.identity(serial_link(serial_number="A/B C:1"))
    assert SAFE.match(odd.key) and odd.source == "USB serial number"


def test_without_a_serial_number_the_vid_pid_and_port_name_the_board():
    a = MOTIONCAL.identity(serial_link("/dev/ttyUSB0", vid=0x1A86, pid=0x7523))
    assert (a.key, a.source) == ("motioncal-usb-1a86_7523-at-dev_ttyUSB0", "USB VID/PID and port")
    assert MOTIONCAL.identity(serial_link("/dev/ttyUSB1", vid=0x1A86, pid=0x7523)).key != a.key
    assert MOTIONCAL.identity(TransportInfo("COM7", "serial", vid=0x1A86, pid=0x7523)).key == \
        "motioncal-usb-1a86_7523-at-COM7"
    hid = BoardInfo("hid", name="HID sensor hub", frame="Win8")
    by_path = hid.identity(TransportInfo("hid://1a86:7523", "hid-sensor", vid=0x1A86, pid=0x7523,
                                         extra={"path": b"/dev/hidraw3"}))
    assert (by_path.key, by_path.source) == ("hid-usb-1a86_7523-at-dev_hidraw3", "USB VID/PID and port")


def test_a_board_id_wins_where_it_tells_units_apart_and_not_where_it_names_a_model():
    native = BoardInfo("native", name="bench", board_id=77)
    link = serial_link(serial_number="S1")
    assert native.identity(link).source == "board id" and native.identity(link).key == native.key == "native-bench-77"
    nxp = BoardInfo("nxp", name="FRDM-K64F", board_id=5, shield_id=2, board_id_is_unique=False)
    assert nxp.identity(link).source == "USB serial number" and nxp.identity(link).key == "nxp-usb-16c0_0483-sn-S1"
    assert nxp.identity(None).key == "nxp-FRDM_K64F-5" and nxp.identity(None).source == "board name only"
    nothing = MOTIONCAL.identity(TransportInfo("serial:///dev/pts/3", "serial"))  # a pty: nothing to go by
    assert (nothing.key, nothing.source) == ("motioncal-MotionCal_compatible_board", "board name only")


def test_the_nxp_decoder_marks_its_board_byte_as_a_model_code():
    board, _ = announced("sim://?dialect=nxp&speed=max")
    assert board.board_id == 5 and board.board_id_is_unique is False


def test_the_view_says_how_the_key_was_chosen(tmp_path):
    session = CalibrationSession(store_dir=tmp_path)
    assert session.view().board_key is None and session.view().board_key_source is None
    session.on_board(MOTIONCAL, serial_link(serial_number="99"))
    view = session.view()
    assert (view.board_key, view.board_key_source) == ("motioncal-usb-16c0_0483-sn-99", "USB serial number")
    assert view.board_key_source in KEY_SOURCES
    # saving stores under that key, and the same board on another port finds it
    session.calibrator = MagCalibrator(session.params, initial=cal())
    path = session.save()
    assert path.name == "motioncal-usb-16c0_0483-sn-99.json"
    moved = CalibrationSession(store_dir=tmp_path)
    moved.on_board(MOTIONCAL, serial_link("/dev/ttyACM5", serial_number="99"))
    assert moved.magnetic is not None


def test_the_pipeline_hands_the_link_to_the_calibration(tmp_path):
    info = serial_link(serial_number="E66038B713")
    board = BoardInfo("motioncal", name="MotionCal-compatible board")

    class Device_:
        transport = type("T", (), {"info": info})()
        taps = []
        dialect = "motioncal"
        sent = False

        def poll(self, timeout_s=0.05, max_bytes=65536):
            time.sleep(timeout_s)
            if not self.sent:
                self.sent = True
                return [board]
            return []

        def write(self, data):
            pass

        def stats(self):
            return {"bytes": 0, "messages": 0, "errors": 0}

        def close(self):
            pass

    store.save_magnetic("motioncal-usb-16c0_0483-sn-E66038B713", cal(v=(5.0, 6.0, 7.0)), tmp_path)
    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: Device_())
    pipe.start("serial:///dev/ttyACM0")
    try:
        assert wait_until(lambda: pipe.snapshot().calibration.magnetic is not None, 60)
        c = pipe.snapshot().calibration
        assert c.board_key_source == "USB serial number" and c.magnetic.hard_iron_ut == (5.0, 6.0, 7.0)
    finally:
        pipe.stop()


def test_a_calibration_not_fitted_here_shows_its_own_figures_and_where_it_came_from(tmp_path):
    from web.magcal_view import quality_html

    board, link = announced("sim://?profile=tumble&seed=4&speed=max")
    own = MagCalibration(model=10, hard_iron_ut=(22.0, -31.0, 45.0), field_ut=48.3, fit_error_pct=0.0,
                         gaps_pct=0.0, variance_pct=0.0, wobble_pct=0.0, inclination_deg=65.0)
    known = CalibrationSession(store_dir=tmp_path)
    known.on_board(board, link, known=own)
    html = quality_html(known.view())
    # the empty live buffer read "Gaps 100.0 %" beside a calibration that is right: its own figures instead
    assert "in use (the simulator&#x27;s own iron)" in html or "in use (the simulator's own iron)" in html
    assert "100.0" not in html and "0 points" not in html and "figures from when it was fitted" in html
    store.save_magnetic(known.board_key, cal(v=(610.0, -520.0, 590.0)), tmp_path)
    stored = CalibrationSession(store_dir=tmp_path)
    stored.on_board(board, link, known=own)
    assert "in use (stored)" in quality_html(stored.view())
    stored.start()  # a live fit of this session: the live buffer's figures, judged against the limits
    assert "calibrating" in quality_html(stored.view()) and "points" in quality_html(stored.view())

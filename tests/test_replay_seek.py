"""A seek typed into a playing replay's position field is applied, checked, and not overwritten by a refresh (#29, 6).

viser stores a page's new value in the handle on its event loop and runs the tab's callback later, on its thread
pool; the refresh loop writes the position from its own thread meanwhile. These tests drive the real viser handles
(no page) through that order of events.
"""

from __future__ import annotations

import asyncio
import math
from types import SimpleNamespace

import pytest
import viser
from viser._gui_handles import GuiEvent
from viser._messages import GuiUpdateMessage

from studio.pipeline import Command
from web.tabs.replay import USER_HOLD_S, ReplayTab


@pytest.fixture
def tab(port, tmp_path):
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    posted: list[Command] = []
    clock_s = [100.0]
    pipeline = SimpleNamespace(post=posted.append, params=SimpleNamespace(recordings_dir=str(tmp_path)))
    replay = ReplayTab(server.gui, pipeline, clock=lambda: clock_s[0])
    yield SimpleNamespace(replay=replay, server=server, posted=posted, clock_s=clock_s)
    server.stop()


def _snap(position_s: float, duration_s: float = 20.0):
    return SimpleNamespace(replay={"position_s": position_s, "duration_s": duration_s, "paused": False,
                                   "at_end": False, "waiting_for_page": False, "file": "bench.sfr", "note": "",
                                   "markers": (), "speed": 1.0, "fraction": position_s / duration_s})


def _page_sets(t, value: float) -> None:
    """What viser does with a page's update of the position, up to handing the callback to its thread pool:
    the handle holds the value (no client is connected, so viser dispatches no callback: `_run_callback` is
    the pool's late run)."""
    handle = t.replay.replay_position
    message = GuiUpdateMessage(handle._impl.uuid, {"value": value})
    asyncio.run_coroutine_threadsafe(t.server.gui._handle_gui_updates(0, message), t.server.gui._event_loop).result(30)
    assert handle.value == value or math.isnan(value)


def _run_callback(t) -> None:
    handle = t.replay.replay_position
    for callback in handle._impl.update_cb:
        callback(GuiEvent(client=None, client_id=0, target=handle))


def _seeks(t) -> list[float]:
    return [c.args["at_s"] for c in t.posted if c.name == "replay_seek"]


def test_a_refresh_between_the_users_value_and_its_callback_does_not_lose_the_seek(tab):
    tab.replay.update(_snap(3.4))
    assert tab.replay.replay_position.value == 3.4 and _seeks(tab) == []
    _page_sets(tab, 12.0)
    tab.replay.update(_snap(3.5))  # the playing replay's next refresh comes first
    assert tab.replay.replay_position.value == 12.0  # the user's value is not overwritten
    _run_callback(tab)
    assert _seeks(tab) == [12.0]  # applied once, by whichever of the two saw it first
    # while the user may still be typing, the refresh leaves the field alone; then it follows the replay again
    tab.clock_s[0] += USER_HOLD_S / 2
    tab.replay.update(_snap(12.2))
    assert tab.replay.replay_position.value == 12.0
    tab.clock_s[0] += USER_HOLD_S
    tab.replay.update(_snap(13.6))
    assert tab.replay.replay_position.value == 13.6 and _seeks(tab) == [12.0]
    tab.replay.update(_snap(13.8))
    assert tab.replay.replay_position.value == 13.8 and _seeks(tab) == [12.0]


@pytest.mark.parametrize("typed, sought", [(20.1, 20.06), (-1.0, 0.0), (math.nan, None), (math.inf, None)])
def test_the_users_position_is_checked_before_it_is_sought(tab, typed, sought):
    tab.replay.update(_snap(3.4, duration_s=20.06))  # the slider ends at 20.1, the recording at 20.06
    _page_sets(tab, typed)
    _run_callback(tab)
    assert _seeks(tab) == ([] if sought is None else [sought])
    tab.replay.update(_snap(3.5, duration_s=20.06))
    if sought is None:  # nothing sought: the field shows the replay's position again at once
        assert tab.replay.replay_position.value == 3.5

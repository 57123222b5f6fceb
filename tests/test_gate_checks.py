"""What the gate checks in a tab's messages, on their own: uploads by the bytes that arrive, GUI updates by what they set."""

from __future__ import annotations

from web.gui_updates import update_problem
from web.uploads import MIN_PART_BYTES, UploadLedger

MiB = 2**20


def test_an_upload_that_sends_more_than_it_announced_is_caught_at_the_first_excess_part():
    ledger = UploadLedger(20 * MiB)
    assert ledger.start(1, "t", 1000, 1) is None
    assert ledger.part(1, "t", 0, MiB) is not None, "1 MiB against 1,000 announced"
    assert ledger.part(1, "t", 0, 10) is not None, "the transfer is gone: any further part is no one's"


def test_a_part_count_that_cannot_carry_its_size_is_refused_at_the_start():
    ledger = UploadLedger(20 * MiB)
    refusal = ledger.start(1, "t", 1000, 300)  # the attack: 1,000 bytes announced, 300 parts
    assert refusal is not None and not refusal.too_large
    assert ledger.start(1, "u", 0, 5) is not None and ledger.start(1, "v", 10, 0) is not None
    assert ledger.start(1, "w", 10 * MIN_PART_BYTES, 10) is None


def test_repeated_or_out_of_range_parts_are_caught_and_a_whole_upload_passes():
    ledger = UploadLedger(20 * MiB)
    assert ledger.start(1, "t", 3 * MiB, 3) is None
    assert ledger.part(1, "t", 0, MiB) is None
    assert ledger.part(1, "t", 0, MiB) is not None, "part 0 twice"
    assert ledger.start(1, "t2", 3 * MiB, 3) is None
    assert ledger.part(1, "t2", 3, MiB) is not None, "part 3 of 3"
    assert ledger.start(1, "ok", 20 * MiB, 20) is None
    assert all(ledger.part(1, "ok", i, MiB) is None for i in range(20))
    assert ledger.in_flight_bytes(1) == 0, "finished"


def test_uploads_in_flight_together_stay_within_the_limit_and_a_refused_one_is_still_counted():
    ledger = UploadLedger(20 * MiB)
    assert ledger.start(1, "a", 15 * MiB, 15) is None
    refusal = ledger.start(1, "b", 10 * MiB, 10)
    assert refusal is not None and refusal.too_large
    assert ledger.start(2, "b", 10 * MiB, 10) is None, "another tab has its own budget"
    # the refused one's parts are counted against what it announced (viser keeps none of them)
    assert all(ledger.part(1, "b", i, MiB) is None for i in range(10))
    ledger2 = UploadLedger(MiB)
    assert ledger2.start(1, "big", 2 * MiB, 2).too_large
    assert ledger2.part(1, "big", 0, 3 * MiB) is not None
    ledger.forget(1)
    assert ledger.in_flight_bytes(1) == 0


def test_a_gui_update_sets_a_value_its_input_can_take_and_nothing_else():
    assert update_problem(1.0, {"value": 2}) is None
    assert update_problem("x", {"value": "y"}) is None
    assert update_problem(True, {"value": True}) is None
    assert update_problem((1.0, 2.0), {"value": [3, 4]}) is None
    assert update_problem(1.0, {"value": "abc"}) is not None
    assert update_problem((1.0, 2.0), {"value": 5}) is not None
    assert update_problem((1.0, 2.0), {"value": ["a", "b"]}) is not None
    for updates in ({"update_cb": 5}, {"removed": True}, {"value": 1.0, "sync_cb": None}, {}, 5, None, [("value", 1)]):
        assert update_problem(1.0, updates) is not None, updates

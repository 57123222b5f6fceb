"""Board keys map one-to-one to calibration files (issue 30, item 7): no two keys share one, none leaves the store."""

from __future__ import annotations

import json
import os

import pytest
from hypothesis import given, settings, strategies as st

from studio.calibration import store
from studio.calibration.board_names import board_key_of, file_stem, legacy_name

TRICKY = ["a/b", "a_b", "a\\b", "a:b", "a b", ".", "..", "...", ".hidden", "", "/", "../../etc/passwd",
          "a%2Fb", "%", "%%", "a.", "a..", "ä", "a\x00b", "board", "CON", "nxp-board-7", "motioncal-usb-16c0_0483"]


def test_distinct_keys_never_share_a_file(tmp_path):
    stems = [file_stem(k) for k in TRICKY]
    assert len(set(stems)) == len(TRICKY)
    for key in TRICKY:
        store.save_section(key, "accel", {"key": key}, tmp_path)
    for key in TRICKY:  # each reads back its own, not the last one saved under a shared name
        entry, err = store.load_section(key, "accel", tmp_path)
        assert err is None and entry["key"] == key
    assert sorted(k for k, _ in store.stored_boards(tmp_path)) == sorted(TRICKY)
    assert len(list(tmp_path.glob("*.json"))) == len(TRICKY)


def test_no_key_leaves_the_store_folder(tmp_path):
    folder = tmp_path / "store"
    for key in TRICKY:
        path = store.board_file(key, folder)
        assert path.parent == folder and path.name not in (".json", "..json") and not path.name.startswith(".")
        assert "/" not in path.name and "\\" not in path.name and "\x00" not in path.name
        store.save_section(key, "accel", {"k": 1}, folder)
    assert sorted(p.parent for p in tmp_path.rglob("*") if p.is_file()) == [folder] * len(TRICKY)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=40), st.text(max_size=40))
def test_the_file_name_is_injective_and_reversible(a, b):
    assert board_key_of(file_stem(a)) == a
    assert (file_stem(a) == file_stem(b)) == (a == b)
    stem = file_stem(a)
    assert stem and not stem.startswith(".") and all(c.isascii() and (c.isalnum() or c in "-_.%") for c in stem)


def test_keys_the_studio_makes_keep_their_file_names():
    for key in ("nxp-board-7", "motioncal-usb-16c0_0483-sn-99", "native-sim-still", "bench_1", "v1.2"):
        assert file_stem(key) == legacy_name(key) == key


@pytest.mark.parametrize("stem", ["a%2fb", "a%2", "%zz", "a b", ".", "..", ".json", "a%2Db", "%C3"])
def test_names_no_key_has_are_no_key(stem):
    # lower-case hex, a cut escape, a character file_stem keeps, a leading dot, half a UTF-8 character
    assert board_key_of(stem) is None


def _legacy_file(folder, key: str, offset: float) -> None:
    """A file as the previous studio wrote it: named `legacy_name(key)`, naming its key inside."""
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"format": store.FORMAT, "version": 1, "board": key,
           "sections": {"accel": {"current": {"offset": offset, "saved_at": "2025-01-01T00:00:00Z"}, "history": []}}}
    (folder / f"{legacy_name(key)}.json").write_text(json.dumps(doc), encoding="utf-8")


def test_a_file_of_the_previous_naming_still_reads_and_moves_to_its_own_name_on_save(tmp_path):
    _legacy_file(tmp_path, "bench/1", 0.5)  # bench_1.json, board "bench/1" inside: unambiguous
    assert store.load_section("bench/1", "accel", tmp_path)[0]["offset"] == 0.5
    assert store.load_section("bench_1", "accel", tmp_path) == (None, None)  # not the other key's
    assert [k for k, _ in store.stored_boards(tmp_path)] == ["bench/1"]
    store.save_section("bench/1", "accel", {"offset": 0.7}, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench%2F1.json"]
    entries, err = store.load_entries("bench/1", "accel", tmp_path)
    assert err is None and [e["offset"] for e in entries] == [0.5, 0.7]  # the history went with it


def test_saving_the_key_whose_name_a_legacy_file_took_moves_that_file_to_its_owner(tmp_path):
    _legacy_file(tmp_path, "a/b", 0.5)  # a_b.json, the name key "a_b" now has
    store.save_section("a_b", "accel", {"offset": 0.9}, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a%2Fb.json", "a_b.json"]
    assert store.load_section("a/b", "accel", tmp_path)[0]["offset"] == 0.5
    assert store.load_section("a_b", "accel", tmp_path)[0]["offset"] == 0.9
    assert [k for k, _ in store.stored_boards(tmp_path)] == ["a/b", "a_b"]


def test_a_legacy_file_whose_owner_has_its_own_already_moves_aside(tmp_path):
    _legacy_file(tmp_path, "a/b", 0.5)
    (tmp_path / "a_b.json").rename(tmp_path / "keep.tmp")
    store.save_section("a/b", "accel", {"offset": 0.6}, tmp_path)
    (tmp_path / "keep.tmp").rename(tmp_path / "a_b.json")  # both an own and a legacy file of "a/b"
    assert store.load_section("a/b", "accel", tmp_path)[0]["offset"] == 0.6  # its own is the one in use
    assert store.stored_boards(tmp_path) == [("a/b", tmp_path / "a%2Fb.json")]
    store.save_section("a_b", "accel", {"offset": 0.9}, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a%2Fb.json", "a_b.json", "a_b.json.old"]
    assert store.load_section("a/b", "accel", tmp_path)[0]["offset"] == 0.6
    assert store.load_section("a_b", "accel", tmp_path)[0]["offset"] == 0.9


def test_a_file_named_by_hand_lists_under_its_name(tmp_path):
    doc = {"format": store.FORMAT, "version": 1, "sections": {}}
    (tmp_path / "lab bench.json").write_text(json.dumps(doc), encoding="utf-8")
    (tmp_path / "x%2Fy.json").write_text(json.dumps(doc), encoding="utf-8")
    assert [k for k, _ in store.stored_boards(tmp_path)] == ["lab bench", "x/y"]
    assert os.path.basename(store.board_file("x/y", tmp_path)) == "x%2Fy.json"

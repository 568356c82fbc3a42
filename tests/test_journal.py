"""The experiment journal: records on disk as they are made, resumed, refused under another config."""

import json

import pytest

from taskpose_mjx.evaluation.experiments.journal import Journal, JournalError


def test_records_are_read_back_by_key_after_reopening(tmp_path):
    path = tmp_path / "sub" / "j.jsonl"
    book = Journal(path, {"a": 1, "b": [0.5, 2]})
    book.add(("trial", "mug", 0, 3), [{"x": 0.1, "scores": {"GU[a,1]": 1e-80}}])
    book.add(("codes", "mug", 0), [1, 2, 3])
    again = Journal(path, {"b": [0.5, 2.0], "a": 1.0})  # the same config, written otherwise
    assert len(again) == 2 and ("codes", "mug", 0) in again
    assert again[("trial", "mug", 0, 3)] == [{"x": 0.1, "scores": {"GU[a,1]": 1e-80}}]
    assert ("trial", "mug", 0, 4) not in again
    assert list(again.keys()) == [("trial", "mug", 0, 3), ("codes", "mug", 0)]


def test_a_record_cut_short_is_dropped_and_appends_stay_readable(tmp_path):
    path = tmp_path / "j.jsonl"
    Journal(path, {"a": 1}).add(("k", 1), 1)
    with open(path, "a") as f:
        f.write('{"key": ["k", 2], "val')  # an interrupted write
    book = Journal(path, {"a": 1})
    assert ("k", 2) not in book and book[("k", 1)] == 1
    book.add(("k", 3), 3)
    assert Journal(path, {"a": 1})[("k", 3)] == 3
    assert all(json.loads(line) for line in path.read_text().splitlines())


def test_a_journal_of_another_config_is_refused(tmp_path):
    path = tmp_path / "j.jsonl"
    Journal(path, {"a": 1}).add(("k",), 0)
    with pytest.raises(JournalError, match="another experiment config"):
        Journal(path, {"a": 2})

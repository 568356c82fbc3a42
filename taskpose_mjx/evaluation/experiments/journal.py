"""An experiment's journal: what is done is on disk as soon as it is done, and a rerun resumes.

A JSON-lines file. Its first line holds the hash of the config that decides the records (the
experiment's config without the seeds to run, where outputs go and how progress shows), so a
journal of another config is refused in one line instead of mixed in. Every later line is one
record `{"key": [...], "value": ...}`, appended and flushed to disk (`os.fsync`) as it is made: an
interrupted run (Ctrl-C, a crash, a killed job) loses at most the record being made, and a line cut
short by the interruption is ignored on reading. Records are keyed, so a run with more seeds reuses
those already done.
"""

import json
import os
from collections.abc import Hashable, Iterator, Mapping
from pathlib import Path
from typing import Any

from taskpose_mjx.core.store_config import canonical_json, config_hash


class JournalError(ValueError):
    """A journal that cannot be resumed (another config wrote it)."""


class Journal:
    """Keyed records appended to a JSON-lines file (module docstring).

    Args:
      path: the file; created with its folder when missing, resumed when there.
      config: the JSON-safe config that decides the records (hashed).

    Raises:
      JournalError: when the file was written under another config.
    """

    def __init__(self, path: str | os.PathLike, config: Mapping[str, Any]):
        self.path = Path(path)
        self.hash = config_hash(config)
        self._records: dict[Hashable, Any] = {}
        if self.path.exists() and self.path.stat().st_size:
            text = self.path.read_text()
            if not text.endswith("\n"):  # a record cut short: drop it, so appends start clean
                text = text[: text.rfind("\n") + 1]
                with open(self.path, "w") as f:
                    f.write(text)
            lines = text.splitlines()
            head = (_parse(lines[0]) if lines else None) or {}
            if head.get("config_hash") != self.hash:
                raise JournalError(
                    f"{self.path} was written by another experiment config (hash "
                    f"{str(head.get('config_hash'))[:12]}, this one {self.hash[:12]}); delete it "
                    "or choose another results_dir"
                )
            for line in lines[1:]:
                record = _parse(line)
                if record is not None:
                    self._records[_key(record["key"])] = record["value"]
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            head = {"config_hash": self.hash, "config": json.loads(canonical_json(config))}
            self._append(head, truncate=True)

    def __contains__(self, key: Hashable) -> bool:
        return _key(key) in self._records

    def __getitem__(self, key: Hashable) -> Any:
        return self._records[_key(key)]

    def __len__(self) -> int:
        return len(self._records)

    def keys(self) -> Iterator[Hashable]:
        """The keys of the records, in the order they were first written."""
        return iter(self._records)

    def add(self, key: Hashable, value: Any) -> None:
        """Records `value` (JSON-safe) under `key` (a tuple of JSON scalars), on disk at once."""
        self._append({"key": list(key) if isinstance(key, tuple) else key, "value": value})
        self._records[_key(key)] = value

    def _append(self, record: Mapping, truncate: bool = False) -> None:
        with open(self.path, "w" if truncate else "a") as f:
            f.write(json.dumps(record, allow_nan=True) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _key(key: Any) -> Hashable:
    return tuple(_key(k) for k in key) if isinstance(key, (list, tuple)) else key


def _parse(line: str) -> Any:
    try:
        return json.loads(line)
    except json.JSONDecodeError:  # a line cut short by an interruption
        return None

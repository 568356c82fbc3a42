"""What identifies a store's contents: the canonical JSON of its outcome-relevant config and its hash.

A store records the config its outcomes depend on and the sha256 of that config's canonical JSON;
resuming is allowed only with the same hash, and a refusal names the differences.
"""

import hashlib
import json
from collections.abc import Mapping


def canonical_json(value: object) -> str:
    """The canonical JSON text of a JSON-safe value (sorted keys, no whitespace, no NaN)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _floats(value: object) -> object:
    # `grip_force=40` on the command line and `40.0` in a yaml file are the same config.
    if isinstance(value, Mapping):
        return {k: _floats(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_floats(v) for v in value]
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def config_hash(config: Mapping) -> str:
    """sha256 (hex) of the canonical JSON of an outcome-relevant config, integers as floats."""
    return hashlib.sha256(canonical_json(_floats(config)).encode()).hexdigest()


def config_diff(old: object, new: object, prefix: str = "") -> list[str]:
    """Human-readable differences between two JSON-safe configs, as `key.path: old -> new`."""
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            path = f"{prefix}.{key}" if prefix else str(key)
            if key not in new:
                out.append(f"{path}: {canonical_json(old[key])} -> (absent)")
            elif key not in old:
                out.append(f"{path}: (absent) -> {canonical_json(new[key])}")
            else:
                out.extend(config_diff(old[key], new[key], path))
        return out
    if canonical_json(old) != canonical_json(new):
        return [f"{prefix or '(root)'}: {canonical_json(old)} -> {canonical_json(new)}"]
    return []

"""Functions that tests run inside a pool worker; this module itself imports nothing heavy."""

import sys


def jax_imported() -> bool:
    """Whether JAX has been imported in this process."""
    return "jax" in sys.modules


def init_with_payload(payload, fail: bool = False) -> int:
    """A worker's init with a large argument, as a mesh's hulls are; raises if `fail`."""
    if fail:
        raise ValueError("this worker's init fails")
    return len(payload)


def code_by_sign(state, chunk) -> list[int]:
    """Codes 2 (success) where the first error is positive, else 1 (failure)."""
    (errors,) = chunk
    return [2 if e[0] > 0 else 1 for e in errors]

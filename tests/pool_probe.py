"""Functions that tests run inside a pool worker; this module itself imports nothing heavy."""

import sys


def jax_imported() -> bool:
    """Whether JAX has been imported in this process."""
    return "jax" in sys.modules

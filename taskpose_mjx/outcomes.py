"""The outcome codes of a simulated cell: what a store holds, a task returns and a plot colours.

This is the only definition of the codes. `Outcome` is an `IntEnum`, so a member is its code
(`Outcome.SUCCESS == 2`) wherever numpy, JAX or Zarr expect an integer.
"""

import enum


class Outcome(enum.IntEnum):
    """The outcome of one cell.

    NOT_COMPUTED (0) is the store's fill value; FAILURE (1): the task did not succeed; SUCCESS (2);
    UNSTABLE (3): a success that slipped or turned in the hand beyond the thresholds; INVALID (4):
    the cell cannot be simulated as asked (the tool starts inside the support, the simulation
    diverged).
    """

    NOT_COMPUTED = 0
    FAILURE = 1
    SUCCESS = 2
    UNSTABLE = 3
    INVALID = 4

    @property
    def key(self) -> str:
        """The snake-case name used in store attributes and summaries, e.g. `not_computed`."""
        return self.name.lower()

    @property
    def colour(self) -> str:
        """The colour every figure draws this outcome in (hex RGB)."""
        return _COLOURS[self]


_COLOURS = {
    Outcome.NOT_COMPUTED: "#e6e6e6",
    Outcome.FAILURE: "#d62728",
    Outcome.SUCCESS: "#2ca02c",
    Outcome.UNSTABLE: "#f2c12e",
    Outcome.INVALID: "#555555",
}

# The codes a finished cell may hold, and those that count as the task succeeding.
SIMULATED = (Outcome.FAILURE, Outcome.SUCCESS, Outcome.UNSTABLE, Outcome.INVALID)
SUCCEEDED = (Outcome.SUCCESS, Outcome.UNSTABLE)

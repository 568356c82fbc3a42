"""Agreement of one simulator's outcome codes with a reference's (native MuJoCo) on the same cells.

Per-class recall and Cohen's kappa over the outcome codes, as the agreement target in DESIGN.md
states them; the tests and `benchmarks/physics.py` and `benchmarks/gpu.py` report them.
"""

import numpy as np

from taskpose_mjx.outcomes import Outcome

_CODES = (Outcome.FAILURE, Outcome.SUCCESS, Outcome.UNSTABLE, Outcome.INVALID)


def agreement(reference: np.ndarray, other: np.ndarray) -> dict:
    """How well one simulator's outcome codes match a reference's on the same cells.

    Args:
        reference: (n,) uint8 codes of the reference (native MuJoCo), each 1..4.
        other: (n,) codes of the simulator under test.

    Returns:
        `confusion` (4x4 counts, rows reference codes 1..4, columns other), `recall` (per
        reference class among failure, success and unstable that occurs: the fraction the other
        simulator gave the same code) and Cohen's `kappa` over the four codes.

    Raises:
        ValueError: if the arrays differ in shape, are empty, or hold a code outside 1..4.
    """
    reference, other = np.asarray(reference, int), np.asarray(other, int)
    if reference.shape != other.shape or reference.ndim != 1 or len(reference) == 0:
        raise ValueError(
            f"reference and other must be equal non-empty 1-D arrays, got shapes "
            f"{reference.shape} and {other.shape}"
        )
    for name, codes in (("reference", reference), ("other", other)):
        if codes.min() < 1 or codes.max() > 4:
            raise ValueError(f"{name} holds codes outside 1..4 (0 means not computed)")
    c = np.zeros((4, 4), int)
    np.add.at(c, (reference - 1, other - 1), 1)
    n = c.sum()
    chance = (c.sum(0) * c.sum(1)).sum() / n**2
    kappa = (np.trace(c) / n - chance) / (1 - chance) if chance < 1 else 1.0
    recall = {int(k): float(c[k - 1, k - 1] / c[k - 1].sum()) for k in _CODES[:3] if c[k - 1].sum()}
    return {"confusion": c, "recall": recall, "kappa": float(kappa)}

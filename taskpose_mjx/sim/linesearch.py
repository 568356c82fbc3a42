"""MJX jax's line search as a `lax.while_loop`: the same iterations, none after it has converged.

MJX jax (mujoco-mjx 3.17) runs the Newton solver's line search through
`mujoco.mjx._src.solver._while_loop_scan`: a `lax.scan` of `opt.ls_iterations` steps, each a
`lax.cond` that does nothing once the search has converged, which keeps the loop
reverse-differentiable. Under `vmap` a `cond` on a batched predicate becomes a `select` of both
branches, so every cell of a batch pays all `ls_iterations` (40 in the grasp) on every solver
iteration of every step. A `lax.while_loop` of the same condition and body stops when the last cell
of the batch has converged, and `vmap` keeps each converged cell's state as it was: every cell gets
the values of the scan. The grasp rollouts never differentiate, and `grasp_mjx.measure` traces its
steps inside `while_loop_line_search()`. `tests/test_linesearch.py` checks the two against each
other on batches of contact states.
"""

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import jax

from taskpose_mjx.sim import quiet

quiet.import_mjx()  # before the private module below, without warp's import-time lines
from mujoco.mjx._src import solver  # noqa: E402

# What MJX itself runs: restored on exit, whatever else entered in between.
SCAN = solver._while_loop_scan


def _while_loop(cond_fun: Callable, body_fun: Callable, init_val: Any, max_iter: int) -> Any:
    # The condition counts the iterations itself (`ls_iter >= ls_iterations` ends it), so the
    # loop runs at most `max_iter` times, as the scan does.
    del max_iter
    return jax.lax.while_loop(cond_fun, body_fun, init_val)


@contextlib.contextmanager
def while_loop_line_search() -> Iterator[None]:
    """Within the block, MJX jax traces its line search as a `lax.while_loop`.

    Only what is traced inside the block is affected: a function jitted there keeps the loop it
    was traced with. Not for reverse-mode differentiation (a `while_loop` has no transpose).
    """
    solver._while_loop_scan = _while_loop
    try:
        yield
    finally:
        solver._while_loop_scan = SCAN

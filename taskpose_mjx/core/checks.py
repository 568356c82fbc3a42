"""The scorers' value checks for traced calls, staged with `jax.experimental.checkify`.

Called with concrete arrays, `success_probability` and `success_probability_rotation_set` validate
their inputs in numpy and raise `ValueError`. Under `jit` the values are unknown when the function
is traced; with `checked=True` the same checks are staged into the computation as
`checkify.check`s, which a pipeline runs by functionalising it with `checkify.checkify`:

    f = checkify.checkify(jax.jit(partial(success_probability, acceptance, grid, checked=True)))
    err, p = f(estimate, samples, weights)
    err.throw()  # raises JaxRuntimeError naming the first failed check, e.g. zero weights

Without `checkify.checkify` around it, a checked call cannot be staged (JAX refuses a `check`
that was not functionalised); unchecked calls stage nothing and cost nothing.
"""

import jax
import jax.numpy as jp
from jax.experimental import checkify

from taskpose_mjx.core.success_probability import ROTATION_TOLERANCE


def finite(name: str, x: jax.Array) -> None:
    """Stages: every value of `x` is finite."""
    checkify.check(jp.all(jp.isfinite(x)), f"{name} must be finite (found NaN or inf)")


def weights(name: str, w: jax.Array, axis: int | None = None) -> None:
    """Stages: `w` is finite, non-negative and sums (along `axis`) to more than zero."""
    finite(name, w)
    checkify.check(
        jp.all(w >= 0), f"{name} must be non-negative, got a minimum of {{low}}", low=jp.min(w)
    )
    where = "" if axis is None else " in every row"
    checkify.check(
        jp.all(jp.sum(w, axis=axis) > 0), f"{name} must have a positive sum{where} (got zero)"
    )


def rotations(name: str, r: jax.Array) -> None:
    """Stages: `r` (n, 3, 3) holds finite rotations, orthonormal within 1e-4, not reflections."""
    finite(name, r)
    gram = jp.einsum("nki,nkj->nij", r, r, precision=jax.lax.Precision.HIGHEST)
    error = jp.max(jp.abs(gram - jp.eye(3, dtype=gram.dtype)))
    checkify.check(
        error <= ROTATION_TOLERANCE,
        f"{name} must have orthonormal rotations (tolerance {ROTATION_TOLERANCE}); "
        "worst error {error}",
        error=error,
    )
    checkify.check(
        jp.all(jp.linalg.det(r) > 0),
        f"{name} must hold rotations, not reflections (determinant -1)",
    )


def poses(name: str, t: jax.Array) -> None:
    """Stages: `t` (n, 4, 4) holds finite rigid transforms."""
    finite(name, t)
    last = jp.max(jp.abs(t[:, 3] - jp.array([0.0, 0.0, 0.0, 1.0], t.dtype)))
    checkify.check(
        last <= ROTATION_TOLERANCE,
        f"{name} must be homogeneous transforms with last row [0, 0, 0, 1]",
    )
    rotations(name, t[:, :3, :3])


def acceptance(a: jax.Array) -> None:
    """Stages: a float acceptance is finite and in [0, 1] (a bool one always is)."""
    if a.dtype == jp.bool_:
        return
    checkify.check(
        jp.all(jp.isfinite(a) & (a >= 0) & (a <= 1)),
        "acceptance values must be finite and in [0, 1]",
    )


def p_thres(p: jax.Array) -> None:
    """Stages: `p_thres` is finite and in [0, 1)."""
    checkify.check(
        jp.isfinite(p) & (p >= 0) & (p < 1),
        "p_thres must be a finite scalar in [0, 1), got {p}",
        p=p,
    )

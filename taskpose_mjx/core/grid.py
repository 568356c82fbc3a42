"""The discrete 6-DoF error grid `{ε_n}` over which acceptance is simulated and probability binned.

Axis order is `(tx, ty, tz, rx, ry, rz)`. A non-periodic axis with limit `N` and step `δ` holds the
`round(2N/δ) + 1` values `-N + kδ`; the rx or rz axis with `N >= π - 1e-4` is periodic and holds the
`round(2π/δ)` values `-π + kδ`, its nearest-cell indices wrapping around. ry never is: the Euler
angles put it in `[-π/2, π/2]`, so an ry limit above π/2 is clamped to π/2 (with a warning) and no
grid holds ry values that no error can reach. The nearest cell of a value `v` is
`round((v - v0) / δ)` per axis; a non-periodic index outside `[0, K)` lies outside the grid.
"""

import dataclasses
import functools
import math
import warnings
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jp
import numpy as np
from jax.typing import ArrayLike
from scipy.spatial.transform import Rotation

AXIS_NAMES = ("tx", "ty", "tz", "rx", "ry", "rz")
PERIODIC_TOLERANCE = 1e-4
# ry's canonical range is [-RY_LIMIT, RY_LIMIT] (scipy's extrinsic 'xyz' branch).
RY_LIMIT = math.pi / 2
# A limit is a multiple of its step when 2N/δ is this close to an integer (in units of steps).
_MULTIPLE_TOLERANCE = 1e-3


def _three(name: str, value: Sequence[float]) -> tuple[float, float, float]:
    values = tuple(float(v) for v in value)
    if len(values) != 3:
        raise ValueError(f"{name} must have three values, got {len(values)}: {value!r}")
    if not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return values  # type: ignore[return-value]


def _count(name: str, span: float, step: float, hint: str = "") -> int:
    steps = span / step
    k = round(steps)
    if abs(steps - k) > _MULTIPLE_TOLERANCE:
        raise ValueError(
            f"{name}: the span {span:g} is not a multiple of the step {step:g} ({steps:.6g} steps)"
            + hint
        )
    return k


def _is_periodic(axis: str, limit: float) -> bool:
    return axis in ("rx", "rz") and limit >= math.pi - PERIODIC_TOLERANCE


def _clamp_ry(r_limits: tuple[float, float, float]) -> tuple[float, float, float]:
    rx, ry, rz = r_limits
    if ry > RY_LIMIT + PERIODIC_TOLERANCE:
        warnings.warn(
            f"ErrorGrid: the ry limit {ry:g} lies beyond ry's range [-pi/2, pi/2] (extrinsic "
            "'xyz' Euler angles); clamped to pi/2, so that no ry value is unreachable",
            UserWarning,
            stacklevel=4,
        )
    # Within the tolerance it is pi/2 as written (e.g. 1.5708) and becomes pi/2 exactly.
    return rx, min(ry, RY_LIMIT), rz


@dataclasses.dataclass(frozen=True)
class ErrorGrid:
    """A discrete grid of pose errors, hashable so that it can be a static argument of `jax.jit`.

    Args:
      t_limits: translation limits `N` (metres) of tx, ty, tz; 0 gives a single value.
      t_step: translation step `δt` (metres), shared by the three translation axes.
      r_limits: rotation limits (radians) of rx, ry, rz; `>= π - 1e-4` makes rx or rz periodic.
        An ry limit above π/2 is clamped to π/2 (a warning says so when it was more than 1e-4
        above), since no error has a larger |ry|; the stored `r_limits` hold the clamped value.
      r_step: rotation step `δr` (radians), shared by the three rotation axes.

    Raises:
      ValueError: on a non-positive step, a negative or non-finite limit, a rotation limit above π,
        or a limit that is not a multiple of its step (`2π` for a periodic axis; π/2 for a clamped
        ry limit).
    """

    t_limits: tuple[float, float, float]
    t_step: float
    r_limits: tuple[float, float, float]
    r_step: float

    def __post_init__(self):
        object.__setattr__(self, "t_limits", _three("t_limits", self.t_limits))
        object.__setattr__(self, "r_limits", _clamp_ry(_three("r_limits", self.r_limits)))
        for name in ("t_step", "r_step"):
            step = float(getattr(self, name))
            if not (math.isfinite(step) and step > 0.0):
                raise ValueError(f"{name} must be a positive number, got {getattr(self, name)!r}")
            object.__setattr__(self, name, step)
        if max(self.r_limits) > math.pi + PERIODIC_TOLERANCE:
            raise ValueError(f"r_limits must not exceed pi, got {self.r_limits!r}")
        for name, axes, limits, step in (
            ("t_limits", AXIS_NAMES[:3], self.t_limits, self.t_step),
            ("r_limits", AXIS_NAMES[3:], self.r_limits, self.r_step),
        ):
            for axis, limit in zip(axes, limits, strict=True):
                # A limit that is a multiple of its step puts zero error on a cell.
                span = 2 * math.pi if _is_periodic(axis, limit) else limit
                hint = ""
                if axis == "ry" and limit == RY_LIMIT:
                    hint = "; ry reaches at most pi/2: give ry a limit that is a multiple of r_step"
                _count(f"{name} ({axis})", span, step, hint)

    @functools.cached_property
    def periodic(self) -> tuple[bool, ...]:
        """Whether each of the six axes wraps around (rx or rz with a limit of π; never ry)."""
        limits = self.t_limits + self.r_limits
        return tuple(_is_periodic(a, n) for a, n in zip(AXIS_NAMES, limits, strict=True))

    @functools.cached_property
    def steps(self) -> tuple[float, ...]:
        """The step of each axis; a periodic axis uses exactly `2π / K`."""
        out = [self.t_step] * 3
        for periodic in self.periodic[3:]:
            out.append(2 * math.pi / round(2 * math.pi / self.r_step) if periodic else self.r_step)
        return tuple(out)

    @functools.cached_property
    def starts(self) -> tuple[float, ...]:
        """The first value `v0` of each axis."""
        limits = self.t_limits + self.r_limits
        return tuple(-math.pi if p else -n for n, p in zip(limits, self.periodic, strict=True))

    @functools.cached_property
    def shape(self) -> tuple[int, ...]:
        """Number of values along each axis."""
        limits = self.t_limits + self.r_limits
        return tuple(
            round(2 * math.pi / d) if p else round(2 * n / d) + 1
            for n, d, p in zip(limits, self.steps, self.periodic, strict=True)
        )

    @property
    def size(self) -> int:
        """Total number of cells."""
        return math.prod(self.shape)

    @functools.cached_property
    def axes(self) -> tuple[np.ndarray, ...]:
        """The six 1-D arrays of axis values (float64)."""
        params = zip(self.starts, self.steps, self.shape, strict=True)
        return tuple(v0 + d * np.arange(k) for v0, d, k in params)

    def to_attrs(self) -> dict:
        """JSON-safe description; `ErrorGrid.from_attrs` inverts it."""
        return {
            "t_limits": list(self.t_limits),
            "t_step": self.t_step,
            "r_limits": list(self.r_limits),
            "r_step": self.r_step,
            "shape": list(self.shape),
            "periodic": list(self.periodic),
            "axis_names": list(AXIS_NAMES),
        }

    @classmethod
    def from_attrs(cls, attrs: Mapping) -> "ErrorGrid":
        """Rebuilds a grid from `to_attrs()` output (extra keys are derived and ignored)."""
        try:
            return cls(
                tuple(attrs["t_limits"]), attrs["t_step"], tuple(attrs["r_limits"]), attrs["r_step"]
            )
        except KeyError as e:
            raise ValueError(f"grid attributes lack {e.args[0]!r}: {dict(attrs)!r}") from None

    def errors(self, flat_indices: ArrayLike) -> np.ndarray:
        """Error 6-vectors (n, 6) of cells given by flat (C-order) indices."""
        flat = np.asarray(flat_indices, dtype=np.int64).reshape(-1)
        if flat.size and (flat.min() < 0 or flat.max() >= self.size):
            raise ValueError(
                f"flat_indices must lie in [0, {self.size}), got {flat.min()}..{flat.max()}"
            )
        idx = np.unravel_index(flat, self.shape)
        return np.stack([axis[i] for axis, i in zip(self.axes, idx, strict=True)], axis=-1)

    def poses(self, flat_indices: ArrayLike) -> np.ndarray:
        """Error poses (n, 4, 4) of cells given by flat indices."""
        e = self.errors(flat_indices)
        out = np.tile(np.eye(4), (len(e), 1, 1))
        out[:, :3, :3] = Rotation.from_euler("xyz", e[:, 3:]).as_matrix()
        out[:, :3, 3] = e[:, :3]
        return out

    def nearest(
        self, errors: ArrayLike, axes: Sequence[int] = (0, 1, 2, 3, 4, 5)
    ) -> tuple[jax.Array, jax.Array]:
        """Nearest cell of each error 6-vector, in JAX (traceable; the grid is static).

        Args:
          errors: (..., 6) error vectors `(tx, ty, tz, rx, ry, rz)`, or (..., len(axes)) values of
            the given axes.
          axes: the axes the last dimension of `errors` holds, in increasing order; the flat index
            is then over the sub-grid of those axes (e.g. `(3, 4, 5)`: the rotation cells).

        Returns:
          `(flat_index, inside)`: int32 flat C-order indices (clipped into range where outside) and
          a bool mask, False where a non-periodic axis index falls outside `[0, K)`.
        """
        e = jp.asarray(errors)
        if e.shape[-1:] != (len(axes),):
            raise ValueError(f"errors must have shape (..., {len(axes)}), got {e.shape}")
        flat = jp.zeros(e.shape[:-1], jp.int32)
        inside = jp.ones(e.shape[:-1], bool)
        for i, a in enumerate(axes):
            k_max = self.shape[a]
            x = (e[..., i] - self.starts[a]) / self.steps[a]
            if self.periodic[a]:
                k = jp.mod(jp.round(x).astype(jp.int32), k_max)
            else:
                # Clipped before the conversion, so that a huge error cannot wrap into range.
                k = jp.round(jp.clip(x, -1.0, k_max)).astype(jp.int32)
                inside &= (k >= 0) & (k < k_max)
                k = jp.clip(k, 0, k_max - 1)
            flat = flat * k_max + k
        return flat, inside

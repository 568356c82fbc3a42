"""Synthetic trials: what a particle-filter pose tracker reports from eight viewpoints of one object.

The object rests still on the table at its true pose `T` (world frame, z up). The robot looks at it
from eight viewpoints in turn; at each view `v` the tracker reports weighted samples of the object
pose and an estimate, its best guess. The generative model, per view (all draws from one seeded
numpy generator per trial, so that every policy sees the same trial):

1. Occlusion. A trial has an occlusion level `o` (0, about 0.3 or about 0.5); the occluded fraction
   of view `v` is `o * u_v` with `u_v ~ U(0.3, 1.5)` (the occluder hides more from some views), and
   the visible fraction `1 - o * u_v` is what the VC policy reads.
2. Distinctive views. With probability `distinct_rate * visible_v` the view shows what breaks the
   object's symmetry (the box's print, the mug's handle); from the first such view on, the
   symmetry is resolved. The bowl has no such feature: its rotation about its axis stays unresolved.
3. Spread. Information accumulates over views, `I_v = Σ_{u<=v} visible_u (1 + distinctive_u)`, and
   the per-axis standard deviations of the pose noise are `σ (1 + occlusion_gain * o * u_v) / √I_v`
   for `σ = (σ_t, σ_t, σ_t, σ_tilt, σ_tilt, σ_rz)` in the object frame.
4. The true mode. The tracker's belief is centred at `c_v = T · E(ξ_v)⁻¹` with `ξ_v = σ_v ⊙ z_v` and
   `z_v` a unit-variance AR(1) sequence over views (correlation `drift_correlation`), so that the
   truth is a plausible sample of the belief and the belief drifts smoothly as a tracker's does.
   `E` is `se3.pose_from_error`.
5. Symmetry modes while unresolved, each a rotation `S(θ)` about the object's vertical symmetry axis
   (through `axis_xy` of the object frame), applied as `c_v · S(θ)`:
   - `flip` (boxes, bottles): a second mode at `θ = π` holding `1 - m` of the mass, `m ~ U(0.3, 0.7)`;
   - `arc` (the mug, handle hidden): each sample at `θ ~ U(a, a + π)`, a half-turn window `a ~ U(-π, 0)`
     fixed per trial that holds the truth (`θ = 0`): the handle is somewhere on the hidden side;
   - `ring` (the bowl): `θ ~ U(-π, π)`.
6. A spurious mode. With probability `spurious_rate * o * u_v` the view adds a mode translated by
   `spurious_offset` in a random horizontal direction (a wrong local optimum of the tracker), with a
   mass `U(0.1, 0.6)` taken from the others in proportion.
7. Samples and estimate. Each of the `samples` particles picks a mode by mass and gets the noise
   `E(σ_v ⊙ η)`, `η ~ N(0, I)`; weights are `exp(weight_jitter * N(0, 1))` (likelihood-like, not
   informative). The estimate is the centre of the heaviest mode; for `arc` and `ring` a centre at
   `θ ~ U` over the window, the tracker's arbitrary pick along the ambiguity.

Only the distribution and the estimate are the tracker's output; the true pose is for scoring.
"""

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from taskpose_mjx.core.error_space import sample_errors


@dataclasses.dataclass(frozen=True)
class Symmetry:
    """The symmetry a view may leave unresolved.

    Attributes:
      kind: `flip` (a half turn), `arc` (a half-turn window of angles) or `ring` (any angle), all
        rotations about the vertical axis through `axis_xy`.
      axis_xy: where that axis meets the table, in the object frame (m).
    """

    kind: str
    axis_xy: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if self.kind not in ("flip", "arc", "ring"):
            raise ValueError(f"symmetry kind must be flip, arc or ring, got {self.kind!r}")


# The mug's body axis is 12.3 mm off the frame origin: its bounds include the handle
# (conf/object/mug.yaml).
SYMMETRIES = {
    "cracker_box": Symmetry("flip"),
    "mustard_bottle": Symmetry("flip"),
    "bleach_cleanser": Symmetry("flip"),
    "bowl": Symmetry("ring"),
    "mug": Symmetry("arc", (-0.0123, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """Parameters of the synthetic tracker (see the module docstring for their roles).

    Attributes:
      views: viewpoints per trial.
      samples: particles per view.
      sigma_t: translation noise (m) of a fully visible first view, per axis.
      sigma_tilt: rotation noise about the object's x and y (rad).
      sigma_rz: rotation noise about its z (rad).
      occlusion_gain: how much occlusion widens the noise.
      distinct_rate: probability that a fully visible view is distinctive.
      drift_correlation: AR(1) correlation of the belief's offset between views.
      spurious_rate: per unit occlusion, probability of a spurious mode.
      spurious_offset: its translation (m).
      weight_jitter: log-standard deviation of the particle weights.
    """

    views: int = 8
    samples: int = 1000
    sigma_t: float = 0.004
    sigma_tilt: float = 0.026
    sigma_rz: float = 0.07
    occlusion_gain: float = 2.5
    distinct_rate: float = 0.5
    drift_correlation: float = 0.7
    spurious_rate: float = 0.6
    spurious_offset: float = 0.03
    weight_jitter: float = 0.3

    def __post_init__(self):
        if self.views < 1 or self.samples < 2:
            raise ValueError("trials need at least one view and two samples")
        for name in ("sigma_t", "sigma_tilt", "sigma_rz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if not 0 <= self.drift_correlation < 1:
            raise ValueError("drift_correlation must be in [0, 1)")


@dataclasses.dataclass(frozen=True)
class View:
    """The tracker's output at one viewpoint, with the truth kept for scoring.

    Attributes:
      estimate: (4, 4) the tracker's estimate.
      samples: (N, 4, 4) pose samples.
      weights: (N,) their weights.
      visible_fraction: visible fraction of the object.
      resolved: whether the symmetry was resolved by this view.
      spurious: whether a spurious mode is present.
    """

    estimate: np.ndarray
    samples: np.ndarray
    weights: np.ndarray
    visible_fraction: float
    resolved: bool
    spurious: bool


@dataclasses.dataclass(frozen=True)
class Trial:
    """One trial: an object at its true pose seen from `len(views)` viewpoints."""

    object_name: str
    occlusion: float
    seed: tuple[int, ...]
    true_pose: np.ndarray
    views: tuple[View, ...]

    def true_error(self, view: int) -> np.ndarray:
        """The estimate's true error 6-vector `inv(estimate) @ true_pose` at a view (0-based)."""
        est = self.views[view].estimate
        return np.asarray(sample_errors(est, self.true_pose[None]), np.float64)[0]


def _pose(euler_xyz: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.zeros(np.broadcast_shapes(euler_xyz.shape[:-1], pos.shape[:-1]) + (4, 4))
    t[..., :3, :3] = (
        Rotation.from_euler("xyz", euler_xyz.reshape(-1, 3))
        .as_matrix()
        .reshape(t.shape[:-2] + (3, 3))
    )
    t[..., :3, 3] = pos
    t[..., 3, 3] = 1.0
    return t


def error_pose(v: np.ndarray) -> np.ndarray:
    """Poses (..., 4, 4) of error 6-vectors (..., 6), in float64 numpy (`se3.pose_from_error`)."""
    return _pose(v[..., 3:], v[..., :3])


def about_axis(theta: np.ndarray, axis_xy: tuple[float, float]) -> np.ndarray:
    """Rotations (..., 4, 4) by `theta` about the vertical axis through `axis_xy`."""
    theta = np.asarray(theta, np.float64)
    a = np.array([axis_xy[0], axis_xy[1], 0.0])
    c, s = np.cos(theta), np.sin(theta)
    t = np.zeros(theta.shape + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 1, 0], t[..., 1, 1] = c, -s, s, c
    t[..., 2, 2] = t[..., 3, 3] = 1.0
    t[..., :3, 3] = a - t[..., :3, :3] @ a
    return t


def make_trial(
    object_name: str, occlusion: float, seed: tuple[int, ...], cfg: TrialConfig = TrialConfig()
) -> Trial:
    """Generates one trial.

    Args:
      object_name: one of `SYMMETRIES`.
      occlusion: the trial's occlusion level in [0, 0.6].
      seed: entropy of the trial's generator (e.g. `(experiment seed, object, trial)`).
      cfg: the tracker model.

    Returns:
      The trial, its views in the order the robot visits them.

    Raises:
      ValueError: on an unknown object or an occlusion level outside [0, 0.6].
    """
    if object_name not in SYMMETRIES:
        raise ValueError(f"no symmetry model for {object_name!r}; known: {sorted(SYMMETRIES)}")
    if not 0.0 <= occlusion <= 0.6:
        raise ValueError(f"occlusion must be in [0, 0.6], got {occlusion}")
    sym = SYMMETRIES[object_name]
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    true_pose = _pose(
        np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)]),
        np.array([rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), 0.0]),
    )
    sigma0 = np.array([cfg.sigma_t] * 3 + [cfg.sigma_tilt] * 2 + [cfg.sigma_rz])
    window = rng.uniform(-math.pi, 0.0)  # the arc's start: the hidden half holds the truth
    z = rng.normal(size=6)
    info, resolved = 0.0, False
    views = []
    for _ in range(cfg.views):
        occluded = min(occlusion * rng.uniform(0.3, 1.5), 0.9)
        visible = 1.0 - occluded
        distinctive = sym.kind != "ring" and rng.random() < cfg.distinct_rate * visible
        resolved |= distinctive
        info += visible * (1.0 + distinctive)
        sigma = sigma0 * (1.0 + cfg.occlusion_gain * occluded) / math.sqrt(info)
        z = cfg.drift_correlation * z + math.sqrt(1 - cfg.drift_correlation**2) * rng.normal(size=6)
        centre = true_pose @ np.linalg.inv(error_pose(sigma * z))

        # Modes as (mass, centre of each sample or of the mode, the estimate's candidate centre).
        n = cfg.samples
        if resolved:
            masses, offsets, est_offsets = [1.0], [np.zeros(n)], [0.0]
        elif sym.kind == "flip":
            m = rng.uniform(0.3, 0.7)
            masses, offsets, est_offsets = (
                [m, 1 - m],
                [np.zeros(n), np.full(n, math.pi)],
                [0, math.pi],
            )
        else:
            lo, hi = (window, window + math.pi) if sym.kind == "arc" else (-math.pi, math.pi)
            masses, offsets, est_offsets = [1.0], [rng.uniform(lo, hi, n)], [rng.uniform(lo, hi)]
        mode_centres = [centre @ about_axis(np.asarray(o), sym.axis_xy) for o in est_offsets]
        sample_centres = [centre @ about_axis(o, sym.axis_xy) for o in offsets]
        spurious = rng.random() < cfg.spurious_rate * occluded
        if spurious:
            mass = rng.uniform(0.1, 0.6)
            angle = rng.uniform(-math.pi, math.pi)
            shift = np.eye(4)
            shift[:2, 3] = cfg.spurious_offset * np.array([math.cos(angle), math.sin(angle)])
            masses = [m * (1 - mass) for m in masses] + [mass]
            mode_centres.append(shift @ mode_centres[0])
            sample_centres.append(shift @ sample_centres[0])
        mode_of = rng.choice(len(masses), size=n, p=np.asarray(masses) / sum(masses))
        base = np.stack(sample_centres)[mode_of, np.arange(n)]
        samples = base @ error_pose(sigma * rng.normal(size=(n, 6)))
        weights = np.exp(cfg.weight_jitter * rng.normal(size=n))
        estimate = mode_centres[int(np.argmax(masses))]
        views.append(View(estimate, samples, weights, visible, bool(resolved), bool(spurious)))
    return Trial(object_name, float(occlusion), tuple(seed), true_pose, tuple(views))

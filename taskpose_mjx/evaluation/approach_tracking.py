"""The robot's approach to the table and the pose tracker that follows the object meanwhile.

The robot drives towards the object from `start` to `end` metres along a heading drawn per trial,
its camera on the object, and the tracker reports a pose distribution at every frame. The tracker
is pluggable (`ApproachTracker`): the IK experiment hands it the object, its true pose and the
camera positions, and reads per frame an estimate, weighted samples, a confidence (what VC reads)
and whether the feature that breaks the object's symmetry has been seen. `SyntheticTracker` is the
fast model below; a rendering tracker (rendered views, sensor noise, a particle filter) plugs in
through the same protocol (`TRACKERS`).

The synthetic tracker, per frame at distance `d` looking along the horizontal unit ray `u`:

1. Spread. Translation noise `sigma_depth * d` along `u`, `sigma_lateral * d` across it in the plane
   and `sigma_vertical * d` vertically (the table's height is known); rotation noise
   `sigma_tilt * d` about the object's x and y, `sigma_rz * d` about its z.
2. The belief's centre is offset from the truth by that spread times a unit AR(1) sequence over
   frames (correlation `drift_correlation`), so that it drifts as a tracker's does.
3. Symmetry, from the object's declaration (`conf/object/*.yaml`): half turns give a second mode at
   a half turn with `1 - m` of the mass (`m ~ U(0.3, 0.7)`, calibrated: the heavier mode holds the
   truth with probability `m`) until a frame resolves it (the box's print seen, probability
   `resolve_rate * end / d` per frame); any turn gives a ring (the bowl, forever) or, while the
   feature is hidden (the mug's handle), a half-turn arc that holds the truth; seeing the feature
   (same rate) resolves it.
4. A spurious mode (a wrong local optimum of the tracker), with probability
   `spurious_rate * d / farthest` per frame: `U(0.2, 0.7)` of the particles shifted by
   `spurious_offset` in a random direction in the table's plane; the estimate follows it when it
   holds the larger share.
5. Samples: each particle gets its mode and the spread's noise; weights `exp(weight_jitter * N)`.
   The estimate is the heavier mode's centre, or a pick along the arc or the ring.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from taskpose_mjx.evaluation.trials import error_pose
from taskpose_mjx.sim.objects import ObjectConfig
from taskpose_mjx.sim.objects.symmetry import about_axis


@dataclasses.dataclass(frozen=True, eq=False)
class Frame:
    """The tracker's output at one frame of the approach (poses in the object's nominal frame).

    Attributes:
        distance: the camera's distance to the object (m).
        estimate: (4, 4) the tracker's estimate.
        samples: (N, 4, 4) pose samples.
        weights: (N,) their weights.
        confidence: the tracker's confidence in [0, 1] (here the visible fraction), what VC reads.
        seen: whether the feature that breaks the object's symmetry has been seen by this frame.
    """

    distance: float
    estimate: np.ndarray
    samples: np.ndarray
    weights: np.ndarray
    confidence: float
    seen: bool


class ApproachTracker(Protocol):
    """A source of per-frame pose distributions during the approach."""

    def track(
        self,
        obj: ObjectConfig,
        true_pose: np.ndarray,
        cameras: np.ndarray,
        seed: Sequence[int],
    ) -> tuple[Frame, ...]:
        """The tracker's frames.

        Args:
            obj: the object (its shape and declared symmetry).
            true_pose: (4, 4) the object's true pose in its nominal frame (for simulation only).
            cameras: (F, 3) camera positions in that frame, in the order the robot passes them.
            seed: entropy of the trial.
        """
        ...


@dataclasses.dataclass(frozen=True)
class SyntheticConfig:
    """The synthetic tracker (module docstring).

    Attributes:
        samples: particles per frame.
        sigma_depth: translation noise along the viewing ray (m per m of distance).
        sigma_lateral: across it, in the plane (m per m).
        sigma_vertical: vertically (m per m).
        sigma_tilt: rotation noise about the object's x and y (rad per m).
        sigma_rz: rotation noise about its z (rad per m).
        resolve_rate: chance that the nearest frame resolves the symmetry (scaled by end / d).
        drift_correlation: AR(1) correlation of the belief's offset between frames.
        spurious_rate: chance of a spurious mode at the farthest frame (scaled by d / farthest).
        spurious_offset: its shift in the table's plane (m), in a random direction.
        confidence: range of the confidence (uniform per frame), what VC reads.
        weight_jitter: log-standard deviation of the particle weights.
    """

    samples: int = 500
    sigma_depth: float = 0.03
    sigma_lateral: float = 0.015
    sigma_vertical: float = 0.005
    sigma_tilt: float = 0.01
    sigma_rz: float = 0.03
    resolve_rate: float = 0.15
    drift_correlation: float = 0.9
    spurious_rate: float = 0.3
    spurious_offset: float = 0.25
    confidence: tuple[float, float] = (0.5, 1.0)
    weight_jitter: float = 0.3

    def __post_init__(self):
        if self.samples < 2:
            raise ValueError(f"tracker.samples must be at least 2, got {self.samples}")
        for f in ("sigma_depth", "sigma_lateral", "sigma_vertical", "sigma_tilt", "sigma_rz"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"tracker.{f} must be non-negative, got {getattr(self, f)}")
        if not 0 <= self.drift_correlation < 1:
            raise ValueError("tracker.drift_correlation must be in [0, 1)")
        for f in ("resolve_rate", "spurious_rate"):
            if not 0 <= getattr(self, f) <= 1:
                raise ValueError(f"tracker.{f} must be in [0, 1], got {getattr(self, f)}")


class SyntheticTracker:
    """The fast tracker model of the module docstring."""

    def __init__(self, cfg: SyntheticConfig = SyntheticConfig()):
        self.cfg = cfg

    def track(
        self, obj: ObjectConfig, true_pose: np.ndarray, cameras: np.ndarray, seed: Sequence[int]
    ) -> tuple[Frame, ...]:
        """The frames of one approach (`ApproachTracker.track`)."""
        cfg, sym = self.cfg, obj.symmetry
        rng = np.random.default_rng(np.random.SeedSequence([*seed, 1]))
        true_pose = np.asarray(true_pose, np.float64)
        R_inv = true_pose[:3, :3].T
        reach = np.linalg.norm(cameras[:, :2] - true_pose[:2, 3], axis=1)
        end, far = float(reach.min()), float(reach.max())
        window = rng.uniform(-math.pi, 0.0)  # the hidden half-turn that holds the truth
        z = rng.normal(size=6)
        # The bowl's ring is never resolved; half turns by the print, the mug's arc by its handle.
        breakable = sym.yaw == "half_turn" or sym.until_seen is not None
        resolved, frames = sym.yaw == "none", []
        for cam in np.asarray(cameras, np.float64):
            ray = true_pose[:2, 3] - cam[:2]
            d = float(np.linalg.norm(ray))
            u = ray / d
            # Translation noise axes (depth, lateral, vertical) in the object frame, and the scales.
            axes = R_inv @ np.array([[u[0], -u[1], 0.0], [u[1], u[0], 0.0], [0.0, 0.0, 1.0]])
            scale = d * np.array(
                [cfg.sigma_depth, cfg.sigma_lateral, cfg.sigma_vertical]
                + [cfg.sigma_tilt, cfg.sigma_tilt, cfg.sigma_rz]
            )
            rho = cfg.drift_correlation
            z = rho * z + math.sqrt(1 - rho**2) * rng.normal(size=6)
            resolves = rng.random() < cfg.resolve_rate * end / d
            resolved |= breakable and resolves
            centre = true_pose @ np.linalg.inv(error_pose(_noise(z, scale, axes)))
            n = cfg.samples
            if resolved:
                offsets, est = np.zeros(n), 0.0
            elif sym.yaw == "half_turn":
                m = rng.uniform(0.3, 0.7)
                mass = m if rng.random() < m else 1.0 - m  # the true mode's mass
                offsets = np.where(rng.random(n) < mass, 0.0, math.pi)
                est = 0.0 if mass >= 0.5 else math.pi
            else:
                lo, hi = (window, window + math.pi) if sym.until_seen else (-math.pi, math.pi)
                offsets, est = rng.uniform(lo, hi, n), rng.uniform(lo, hi)
            samples = centre @ about_axis(offsets, sym.axis_xy)
            estimate = centre @ about_axis(np.asarray(est), sym.axis_xy)
            # A wrong local optimum, more likely far away, shifted in the plane of the table.
            angle, shift_mass = rng.uniform(-math.pi, math.pi), rng.uniform(0.2, 0.7)
            if rng.random() < cfg.spurious_rate * d / far:
                shift = np.eye(4)
                shift[:2, 3] = cfg.spurious_offset * np.array([math.cos(angle), math.sin(angle)])
                moved = rng.random(n) < shift_mass
                samples[moved] = shift @ samples[moved]
                if shift_mass > 0.5:
                    estimate = shift @ estimate
            samples = samples @ error_pose(_noise(rng.normal(size=(n, 6)), scale, axes))
            weights = np.exp(cfg.weight_jitter * rng.normal(size=n))
            confidence = float(rng.uniform(*cfg.confidence))
            seen = bool(resolved and sym.until_seen is not None)
            frames.append(Frame(d, estimate, samples, weights, confidence, seen))
        return tuple(frames)


def _noise(w: np.ndarray, scale: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Error 6-vectors of unit normal draws (..., 6): translations along `axes`, scaled."""
    w = w * scale
    return np.concatenate([w[..., :3] @ axes.T, w[..., 3:]], axis=-1)


TRACKERS = {"synthetic": SyntheticTracker}


def make_tracker(name: str, cfg: SyntheticConfig) -> ApproachTracker:
    """The tracker of a name in `TRACKERS`.

    Raises:
        ValueError: on an unknown name.
    """
    if name not in TRACKERS:
        raise ValueError(f"unknown tracker {name!r}; known trackers: {', '.join(TRACKERS)}")
    return TRACKERS[name](cfg)

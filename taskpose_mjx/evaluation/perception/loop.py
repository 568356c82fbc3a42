"""The perception loop of one trial: the object on the table, eight views, the tracker after each.

`PerceptionLoop(world mesh, model mesh, config)` holds, for one object, the world's observation scene
(the mesh that is rendered, e.g. a real YCB scan), the tracker of the model mesh (what the robot
knows of the object; by default `model.scan_model` of the world's mesh: a scan with scale,
distortion and noise errors, in its own frame) and the tracker's own renderer of its model, for its
confidence. `run(level, seed)` draws the trial from its seed:

1. the true pose: upright on the table, uniform in a square of `scene.placement` and in yaw;
2. the eight viewpoints (`scene.viewpoints`);
3. the occluder, placed so that the first view is `level` occluded, measured from the renders
   (`scene.place_occluder`; `level=None` leaves it off the table);
4. per view: render depth and segmentation, add the sensor's noise, hand the observation (depth,
   segment, camera pose; nothing of the truth) to the tracker, read its posterior and estimate,
   compute its confidence from the rendered estimate, and measure the true occlusion of the view
   for the record (never shown to the tracker or the policies).

Timings of the renders, tracker updates and confidences are kept per trial, so that a run can be
budgeted.
"""

import dataclasses
import math
import time

import jax
import numpy as np

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.evaluation.perception.confidence import tracker_confidence
from taskpose_mjx.evaluation.perception.model import ModelConfig, scan_model
from taskpose_mjx.evaluation.perception.scene import (
    OBJECT,
    ObservationScene,
    Occluder,
    SceneConfig,
    bounding_circle,
    occlusion,
    place_occluder,
    viewpoints,
)
from taskpose_mjx.evaluation.perception.sdf import SdfConfig, load_or_compute
from taskpose_mjx.evaluation.perception.sensor import Camera, Observation, SensorConfig, add_noise
from taskpose_mjx.evaluation.perception.tracker import (
    Posterior,
    Tracker,
    TrackerConfig,
    object_model,
)


@dataclasses.dataclass(frozen=True)
class PerceptionConfig:
    """The perception loop.

    Attributes:
      scene: the observation scene (camera, viewpoints, occluder).
      sensor: the depth noise model (the tracker assumes the same).
      tracker: the particle filter.
      model: the tracker's object model, made from the world's mesh (`model.scan_model`).
      sdf: the resolution of the model's signed distance field.
      confidence_tolerance: depth agreement of the visibility ratio (m).
    """

    scene: SceneConfig = SceneConfig()
    sensor: SensorConfig = SensorConfig()
    tracker: TrackerConfig = TrackerConfig()
    model: ModelConfig = ModelConfig()
    sdf: SdfConfig = SdfConfig()
    confidence_tolerance: float = 0.01


@dataclasses.dataclass(frozen=True, eq=False)
class ViewResult:
    """One view of a trial.

    Attributes:
      camera: the posed camera.
      posterior: the tracker's output after this view.
      confidence: the tracker's visibility ratio of its estimate (what VC reads).
      true_occlusion: the view's occluded fraction, measured from the clean renders (the record's
        truth, never shown to the tracker or a policy).
      points: object pixels with a measurement.
    """

    camera: Camera
    posterior: Posterior
    confidence: float
    true_occlusion: float
    points: int


@dataclasses.dataclass(frozen=True, eq=False)
class PerceptionTrial:
    """One trial: what the tracker made of the views, with the truth kept for scoring.

    Attributes:
      object_name: the object.
      level: the requested first-view occlusion (None: no occluder).
      seed: the trial's entropy.
      true_pose: (4, 4) the object's world pose.
      occluder: the box, or None.
      views: the views in order.
      timings: seconds spent rendering, tracking and computing the confidence.
    """

    object_name: str
    level: float | None
    seed: tuple[int, ...]
    true_pose: np.ndarray
    occluder: Occluder | None
    views: tuple[ViewResult, ...]
    timings: dict[str, float]

    def true_error(self, view: int) -> np.ndarray:
        """The estimate's true error 6-vector `inv(estimate) @ true_pose` at a view (0-based)."""
        est = self.views[view].posterior.estimate
        return np.asarray(sample_errors(est, self.true_pose[None]), np.float64)[0]


class PerceptionLoop:
    """The world, the tracker and its renderer for one object.

    Args:
      name: the object's name (for the records).
      world: `(vertices, faces)` of the mesh that is rendered (object frame, resting on z = 0).
      model: `(vertices, faces)` of the tracker's model; `scan_model(world, cfg.model)` when None.
      cfg: the loop's config.
      sdf_cache: folder of the SDF cache (`sdf.default_cache_dir()` when None).
    """

    def __init__(
        self,
        name: str,
        world: tuple[np.ndarray, np.ndarray],
        model: tuple[np.ndarray, np.ndarray] | None = None,
        cfg: PerceptionConfig = PerceptionConfig(),
        sdf_cache: str | None = None,
    ):
        self.name, self.cfg = name, cfg
        model = scan_model(*world, cfg.model, name) if model is None else model
        self._world_vertices = np.asarray(world[0], float)
        self._world = ObservationScene(*world, cfg.scene.camera)
        self._model_scene = ObservationScene(*model, cfg.scene.camera)
        field = load_or_compute(model[0], model[1], cfg.sdf, sdf_cache)
        self.tracker = Tracker(
            object_model(model[0], model[1], cfg.tracker, field),
            bounding_circle(model[0]),
            cfg.tracker,
            cfg.sensor,
        )

    def close(self) -> None:
        """Frees the renderers."""
        self._world.close()
        self._model_scene.close()

    def __enter__(self) -> "PerceptionLoop":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, level: float | None, seed: tuple[int, ...]) -> PerceptionTrial:
        """One trial (module docstring).

        Args:
          level: the first view's occluded fraction in [0, 0.9], or None for no occluder.
          seed: the trial's entropy, e.g. `(experiment seed, object, trial)`.

        Returns:
          The trial.
        """
        cfg = self.cfg
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        key = jax.random.key(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        pose = np.eye(4)
        yaw = rng.uniform(-math.pi, math.pi)
        pose[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        pose[:2, 3] = rng.uniform(-cfg.scene.placement, cfg.scene.placement, 2)
        self._world.set_object(pose)
        cameras = viewpoints(pose, self._world_vertices, cfg.scene, rng)
        timings = dict(render=0.0, track=0.0, confidence=0.0)
        t0 = time.perf_counter()
        occluder = None
        self._world.set_occluder(None)
        if level is not None:
            occluder, _ = place_occluder(
                self._world, pose, self._world_vertices, cameras[0], level, cfg.scene.occluder, rng
            )
        timings["render"] += time.perf_counter() - t0
        state, views = None, []
        for camera in cameras:
            t0 = time.perf_counter()
            depth, labels = self._world.render(camera)
            noisy, noisy_labels = add_noise(depth, labels, camera, cfg.sensor, rng)
            observation = Observation(noisy, noisy_labels == OBJECT, camera)
            true_occlusion = occlusion(self._world, camera)
            t1 = time.perf_counter()
            key, sub = jax.random.split(key)
            state = self.tracker.step(state, observation, sub, rng)
            posterior = self.tracker.posterior(state)
            t2 = time.perf_counter()
            confidence = tracker_confidence(
                self._model_scene, observation, posterior.estimate, cfg.confidence_tolerance
            )
            t3 = time.perf_counter()
            timings["render"] += t1 - t0
            timings["track"] += t2 - t1
            timings["confidence"] += t3 - t2
            points = int((observation.mask & (observation.depth > 0)).sum())
            views.append(ViewResult(camera, posterior, confidence, true_occlusion, points))
        return PerceptionTrial(self.name, level, tuple(seed), pose, occluder, tuple(views), timings)

"""A Rao-Blackwellised particle filter over the object pose, in the style of PoseRBPF.

PoseRBPF (Deng et al., RSS 2019) keeps translation particles, each with a distribution over a
codebook of 191,808 rotations (37 x 72 x 72 Euler angles at 5°), and updates them frame by frame;
the rotation distribution of a particle is the previous one smoothed by a motion kernel times the
codebook's likelihood at that translation. This tracker does the same with a geometric likelihood
(`likelihood.py`: the observed points against the model's SDF, plus free space) instead of a
learnt codebook, so it needs no training and runs on depth alone.

**Rotation grid.** Euler angles in the project's convention (extrinsic xyz, `R = Rz Ry Rx`, world
frame): rz over the whole circle at `yaw_step` (5°: 72 values, PoseRBPF's step), rx and ry within
`±tilt_limit` at `tilt_step` (±10° at 5°: 5 x 5). 1,800 rotations in all instead of PoseRBPF's
191,808, because the objects rest on a known table in a stable pose: their tilt is small, their
yaw is free, and every ambiguity of these objects (a box's half-turn twin, the bowl's ring, the mug
with its handle hidden) lives in yaw, which the grid covers fully. ±10° reaches the centres of the
CPU maps' outer tilt cells (±10° at 10°); a tracker tilted further would be wrong about an upright
object in any case. A GPU can afford wider tilts (`tilt_limit`) at the same cost per hypothesis.

**Filter.** Per view:

1. *Predict* (from the second view on): resample the translation particles by weight
   (systematic), add Gaussian jitter (`jitter`, the filter's roughening: the object is still, the
   particles must keep exploring), and smooth each copied rotation distribution with a
   [k, 1 - 2k, k] kernel along each grid axis (rz periodic), mixed with a uniform floor so that no
   rotation is ever ruled out for good.
2. *Reset*: a fraction of the particles is replaced by translations drawn from the new view's
   data with a uniform rotation distribution (sensor resetting), so that a belief that locked onto
   a wrong mode while the object was hidden can recover (the mug's handle seen at last).
3. *Update*: `log p(R_j | t_i) += L(t_i, R_j)`, translation weights times the marginal
   `Σ_j p(R_j | t_i) exp L(t_i, R_j)`.

At the first view the translation particles come from the data: candidates drawn in a box around
the observed points' centroid are annealed (`init_rounds`: resample by the marginal likelihood over
a coarse set of upright rotations, jitter, repeat with a smaller jitter), then `translations` of
them are kept and updated with a uniform rotation prior.

**Output.** `Posterior`: the rotation grid (R, 3, 3), rotation probabilities (T, R), translations
(T, 3) and their weights (T,): the form of `success_probability_rotation_set`. Its estimate is the
maximum of the marginal rotation distribution, with the translation averaged over the particles
weighted by their probability of that rotation.
"""

import dataclasses
import functools
import math

import jax
import jax.numpy as jp
import numpy as np
from scipy.spatial.transform import Rotation

from taskpose_mjx.evaluation.perception.likelihood import (
    LikelihoodConfig,
    ObjectModel,
    ViewData,
    free_space_depth,
    log_likelihood,
)
from taskpose_mjx.evaluation.perception.sensor import Observation, SensorConfig, axial_sigma


@dataclasses.dataclass(frozen=True)
class RotationGridConfig:
    """The tracker's rotation grid (module docstring).

    Attributes:
      yaw_step: rz step (degrees); 360 must be a multiple of it.
      tilt_limit: rx and ry span `±tilt_limit` (degrees).
      tilt_step: their step (degrees); the limit must be a multiple of it.
    """

    yaw_step: float = 5.0
    tilt_limit: float = 10.0
    tilt_step: float = 5.0

    def __post_init__(self):
        n = 360.0 / self.yaw_step
        if not (self.yaw_step > 0 and abs(n - round(n)) < 1e-6):
            raise ValueError(f"rotations.yaw_step must divide 360, got {self.yaw_step}")
        k = self.tilt_limit / self.tilt_step if self.tilt_step > 0 else -1
        if not (self.tilt_limit >= 0 and self.tilt_step > 0 and abs(k - round(k)) < 1e-6):
            raise ValueError("rotations.tilt_limit must be a non-negative multiple of tilt_step")

    @property
    def shape(self) -> tuple[int, int, int]:
        """`(n_rx, n_ry, n_rz)`."""
        n_tilt = 2 * round(self.tilt_limit / self.tilt_step) + 1
        return n_tilt, n_tilt, round(360.0 / self.yaw_step)

    def euler(self) -> np.ndarray:
        """(R, 3) Euler angles (rad) of the grid, rz fastest."""
        n_tilt, _, n_yaw = self.shape
        tilt = np.radians(self.tilt_step) * (np.arange(n_tilt) - n_tilt // 2)
        yaw = -math.pi + np.radians(self.yaw_step) * np.arange(n_yaw)
        rx, ry, rz = np.meshgrid(tilt, tilt, yaw, indexing="ij")
        return np.stack([rx, ry, rz], axis=-1).reshape(-1, 3)

    def matrices(self) -> np.ndarray:
        """(R, 3, 3) rotation matrices of the grid."""
        return Rotation.from_euler("xyz", self.euler()).as_matrix()


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """The particle filter.

    Attributes:
      translations: translation particles T.
      points: observed points per view that the likelihood reads (a random subset of the
        segment's pixels).
      model_points: model surface points of the free-space term.
      rotations: the rotation grid.
      likelihood: the likelihood's parameters.
      init_candidates: translation candidates of the first view's annealing.
      init_rounds: their jitter (m) per annealing round.
      init_yaw_stride: the annealing's coarse rotations are the upright ones at every this-many
        grid yaws.
      jitter: per-view Gaussian jitter of the translation particles (m).
      reset_fraction: from the second view on, this fraction of the particles is drawn afresh
        from the new view's data (annealed like the first view's, with a uniform rotation
        distribution): sensor resetting (Lenser and Veloso, 2000), so that a filter that locked
        onto a wrong mode while the object was hidden recovers once it shows.
      reset_candidates: candidates of a reset's annealing.
      reset_rounds: its annealing rounds (the last ones of `init_rounds`).
      rotation_diffusion: `k` of the rotation smoothing kernel.
      rotation_floor: weight of the uniform mixed into each rotation distribution per view.
    """

    translations: int = 32
    points: int = 64
    model_points: int = 128
    rotations: RotationGridConfig = RotationGridConfig()
    likelihood: LikelihoodConfig = LikelihoodConfig()
    init_candidates: int = 256
    init_rounds: tuple[float, ...] = (0.012, 0.006, 0.003, 0.0015)
    init_yaw_stride: int = 3
    jitter: float = 0.003
    reset_fraction: float = 0.25
    reset_candidates: int = 128
    reset_rounds: int = 3
    rotation_diffusion: float = 0.1
    rotation_floor: float = 1e-3

    def __post_init__(self):
        object.__setattr__(self, "init_rounds", tuple(float(r) for r in self.init_rounds))
        for name in (
            "translations",
            "points",
            "model_points",
            "init_candidates",
            "init_yaw_stride",
        ):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"tracker.{name} must be at least 1, got {getattr(self, name)}")
        if not 0.0 <= self.reset_fraction < 1.0:
            raise ValueError("tracker.reset_fraction must lie in [0, 1)")
        if not 1 <= self.reset_rounds <= len(self.init_rounds):
            raise ValueError("tracker.reset_rounds must lie in [1, len(init_rounds)]")
        if not 0.0 <= self.rotation_diffusion < 0.5:
            raise ValueError("tracker.rotation_diffusion must lie in [0, 0.5)")
        if not 0.0 <= self.rotation_floor < 1.0:
            raise ValueError("tracker.rotation_floor must lie in [0, 1)")
        if self.jitter < 0 or any(r < 0 for r in self.init_rounds):
            raise ValueError("tracker jitters must be non-negative")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TrackerState:
    """The filter's belief.

    Attributes:
      translations: (T, 3) world translations of the object frame.
      log_weights: (T,) normalised log weights.
      log_rotation: (T, R) per particle, normalised log probabilities over the rotation grid.
    """

    translations: jax.Array
    log_weights: jax.Array
    log_rotation: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Posterior:
    """The tracker's output at one view, in the form of the factored scorer.

    Attributes:
      rotations: (R, 3, 3) the rotation grid (world frame).
      rotation_probs: (T, R) each translation's distribution over the grid (rows sum to one).
      translations: (T, 3) translation particles.
      translation_weights: (T,) their weights (sum to one).
      estimate: (4, 4) the tracker's estimate.
      grid_shape: `(n_rx, n_ry, n_rz)` of the rotation grid.
      grid_steps: `(tilt step, tilt step, yaw step)` (rad).
    """

    rotations: np.ndarray
    rotation_probs: np.ndarray
    translations: np.ndarray
    translation_weights: np.ndarray
    estimate: np.ndarray
    grid_shape: tuple[int, int, int]
    grid_steps: tuple[float, float, float]

    def joint(self) -> np.ndarray:
        """(T, R) joint probabilities of the hypotheses."""
        return self.translation_weights[:, None] * self.rotation_probs

    def sample(
        self, n: int, rng: np.random.Generator, dequantize: bool = False, jitter: float = 0.0
    ) -> np.ndarray:
        """`n` poses (n, 4, 4) drawn by probability, with replacement.

        Args:
          n: how many.
          rng: the generator.
          dequantize: spread each drawn rotation uniformly within its grid cell (Euler box of
            one step per axis) and each translation by Gaussian `jitter`, so that the samples
            have a density instead of repeating grid points.
          jitter: the translations' standard deviation when dequantizing (m).
        """
        p = self.joint().reshape(-1)
        flat = rng.choice(p.size, size=n, p=p / p.sum())
        ti, ri = np.divmod(flat, len(self.rotations))
        rot = self.rotations[ri]
        pos = self.translations[ti]
        if dequantize:
            steps = np.asarray(self.grid_steps)
            delta = Rotation.from_euler("xyz", rng.uniform(-0.5, 0.5, (n, 3)) * steps)
            rot = (Rotation.from_matrix(rot) * delta).as_matrix()
            pos = pos + jitter * rng.normal(size=pos.shape)
        out = np.tile(np.eye(4), (n, 1, 1))
        out[:, :3, :3] = rot
        out[:, :3, 3] = pos
        return out


def view_data(
    observation: Observation,
    cfg: TrackerConfig,
    sensor: SensorConfig,
    rng: np.random.Generator,
) -> ViewData:
    """The likelihood's input from one observation: a random subset of its object points.

    Args:
      observation: the sensor's output.
      cfg: the tracker config (how many points).
      sensor: the sensor model the tracker assumes (its axial noise).
      rng: the generator of the subset.
    """
    points = observation.points()
    n = len(points)
    chosen = rng.choice(n, size=min(n, cfg.points), replace=False) if n else np.zeros(0, int)
    pts = np.zeros((cfg.points, 3))
    weights = np.zeros(cfg.points)
    pts[: len(chosen)] = points[chosen]
    weights[: len(chosen)] = 1.0
    cam = observation.camera
    depth_of = (pts - cam.pose[:3, 3]) @ cam.pose[:3, :3][:, 2]
    sigma = axial_sigma(np.where(weights > 0, depth_of, 1.0), np.zeros(cfg.points), sensor)
    f32 = functools.partial(jp.asarray, dtype=jp.float32)
    return ViewData(
        points=f32(pts),
        point_weights=f32(weights),
        point_sigma=f32(sigma),
        depth=f32(free_space_depth(observation.depth, cfg.likelihood.free_space_window)),
        camera_rotation=f32(cam.pose[:3, :3]),
        camera_position=f32(cam.pose[:3, 3]),
        focal=f32(cam.config.focal),
        informative=f32(min(1.0, n / cfg.likelihood.reference_pixels)),
    )


def _systematic(key: jax.Array, log_w: jax.Array, n: int) -> jax.Array:
    """`n` indices drawn by systematic resampling of normalised log weights."""
    cdf = jp.cumsum(jp.exp(log_w - jax.nn.logsumexp(log_w)))
    u = (jax.random.uniform(key) + jp.arange(n)) / n
    return jp.clip(jp.searchsorted(cdf, u), 0, log_w.shape[0] - 1)


def _update(
    state: TrackerState,
    model: ObjectModel,
    view: ViewData,
    rotations: jax.Array,
    cfg: TrackerConfig,
) -> TrackerState:
    ll = log_likelihood(model, view, cfg.likelihood, state.translations, rotations)
    post = state.log_rotation + ll
    marginal = jax.nn.logsumexp(post, axis=1)
    log_w = state.log_weights + marginal
    return TrackerState(
        translations=state.translations,
        log_weights=log_w - jax.nn.logsumexp(log_w),
        log_rotation=post - marginal[:, None],
    )


def _diffuse(p: jax.Array, shape: tuple[int, int, int], k: float, floor: float) -> jax.Array:
    """Smooths (T, R) rotation distributions along the grid axes; rz periodic."""
    q = p.reshape((-1, *shape))
    if k > 0:
        q = (1 - 2 * k) * q + k * (jp.roll(q, 1, axis=3) + jp.roll(q, -1, axis=3))
        for axis in (1, 2):
            if q.shape[axis] > 1:
                pad = [(0, 0)] * 4
                pad[axis] = (1, 1)
                e = jp.pad(q, pad, mode="edge")
                lo = jax.lax.slice_in_dim(e, 0, q.shape[axis], axis=axis)
                hi = jax.lax.slice_in_dim(e, 2, q.shape[axis] + 2, axis=axis)
                q = (1 - 2 * k) * q + k * (lo + hi)
    q = q.reshape(p.shape)
    q = q / q.sum(-1, keepdims=True)
    return (1 - floor) * q + floor / q.shape[-1]


def _predict(state: TrackerState, key: jax.Array, cfg: TrackerConfig) -> TrackerState:
    k_resample, k_jitter = jax.random.split(key)
    n = state.translations.shape[0]
    parents = _systematic(k_resample, state.log_weights, n)
    t = state.translations[parents] + cfg.jitter * jax.random.normal(k_jitter, (n, 3))
    p = _diffuse(
        jp.exp(state.log_rotation[parents]),
        cfg.rotations.shape,
        cfg.rotation_diffusion,
        cfg.rotation_floor,
    )
    return TrackerState(t, jp.full((n,), -math.log(n)), jp.log(p))


def _candidates(
    model: ObjectModel,
    view: ViewData,
    rotations: jax.Array,
    extent: jax.Array,
    key: jax.Array,
    n: int,
    count: int,
    rounds: tuple[float, ...],
    cfg: TrackerConfig,
) -> jax.Array:
    """`n` translations drawn from the view's data: `count` candidates in a box around the
    observed points' centroid, annealed over `rounds` (resample by the marginal likelihood over
    `rotations`, jitter), then `n` of them picked by the same marginal."""
    w = view.point_weights
    centroid = (view.points * w[:, None]).sum(0) / jp.maximum(w.sum(), 1.0)
    radius, height = extent[0], extent[1]
    half = jp.stack([radius + 0.01, radius + 0.01, height / 2])
    base = centroid - jp.array([0.0, 0.0, 1.0]) * height / 2
    key, sub = jax.random.split(key)
    c = base + half * jax.random.uniform(sub, (count, 3), minval=-1.0, maxval=1.0)
    for sigma in rounds:
        score = jax.nn.logsumexp(log_likelihood(model, view, cfg.likelihood, c, rotations), axis=1)
        key, k_pick, k_jit = jax.random.split(key, 3)
        c = c[_systematic(k_pick, score, count)]
        c = c + sigma * jax.random.normal(k_jit, c.shape)
    score = jax.nn.logsumexp(log_likelihood(model, view, cfg.likelihood, c, rotations), axis=1)
    return c[_systematic(key, score, n)]


def _initial(
    model: ObjectModel,
    view: ViewData,
    rotations: jax.Array,
    coarse: jax.Array,
    extent: jax.Array,
    key: jax.Array,
    cfg: TrackerConfig,
) -> TrackerState:
    """Annealed translation candidates from the first view, then the first update."""
    n, r = cfg.translations, rotations.shape[0]
    t = _candidates(
        model, view, rotations[coarse], extent, key, n, cfg.init_candidates, cfg.init_rounds, cfg
    )
    state = TrackerState(t, jp.full((n,), -math.log(n)), jp.full((n, r), -math.log(r)))
    return _update(state, model, view, rotations, cfg)


def _step(
    state: TrackerState,
    model: ObjectModel,
    view: ViewData,
    rotations: jax.Array,
    coarse: jax.Array,
    extent: jax.Array,
    key: jax.Array,
    cfg: TrackerConfig,
) -> TrackerState:
    """Predict, reset a fraction of the particles from the new view's data, update."""
    k_predict, k_reset = jax.random.split(key)
    prior = _predict(state, k_predict, cfg)
    n_reset = round(cfg.reset_fraction * cfg.translations)
    if n_reset:
        fresh = _candidates(
            model,
            view,
            rotations[coarse],
            extent,
            k_reset,
            n_reset,
            cfg.reset_candidates,
            cfg.init_rounds[-cfg.reset_rounds :],
            cfg,
        )
        r = rotations.shape[0]
        prior = TrackerState(
            translations=prior.translations.at[-n_reset:].set(fresh),
            log_weights=prior.log_weights,
            log_rotation=prior.log_rotation.at[-n_reset:].set(-math.log(r)),
        )
    return _update(prior, model, view, rotations, cfg)


def _estimate(state: TrackerState, rotations: jax.Array) -> jax.Array:
    w = jp.exp(state.log_weights)
    p = jp.exp(state.log_rotation)
    best = jp.argmax(w @ p)
    a = w * p[:, best]
    t = (a[:, None] * state.translations).sum(0) / a.sum()
    return jp.eye(4).at[:3, :3].set(rotations[best]).at[:3, 3].set(t)


class Tracker:
    """The filter for one object model, its steps jitted once.

    Args:
      model: the object model (SDF and surface points).
      extent: `(radius, height)` of the model's bounding cylinder about its origin (m), for the
        first view's candidates.
      cfg: the filter's config.
      sensor: the sensor model the likelihood assumes (the default `SensorConfig` when None).
    """

    def __init__(
        self,
        model: ObjectModel,
        extent: tuple[float, float],
        cfg: TrackerConfig = TrackerConfig(),
        sensor: SensorConfig | None = None,
    ):
        if model.surface.shape[0] != cfg.model_points:
            raise ValueError(
                f"the model has {model.surface.shape[0]} surface points, the config asks for "
                f"{cfg.model_points}"
            )
        self.cfg, self.model = cfg, model
        self.sensor = sensor if sensor is not None else SensorConfig()
        self.rotations = jp.asarray(cfg.rotations.matrices(), jp.float32)
        n_tilt, _, n_yaw = cfg.rotations.shape
        centre = (n_tilt // 2) * n_tilt + n_tilt // 2  # rx = ry = 0
        self._coarse = jp.asarray(centre * n_yaw + np.arange(0, n_yaw, cfg.init_yaw_stride))
        self._extent = jp.asarray(extent, jp.float32)
        self._initial = jax.jit(functools.partial(_initial, cfg=cfg))
        self._step = jax.jit(functools.partial(_step, cfg=cfg))
        self._estimate = jax.jit(_estimate)
        steps = np.radians(
            [cfg.rotations.tilt_step, cfg.rotations.tilt_step, cfg.rotations.yaw_step]
        )
        self._steps = tuple(float(s) for s in steps)
        self._rotations_np = cfg.rotations.matrices()

    def step(
        self,
        state: TrackerState | None,
        observation: Observation,
        key: jax.Array,
        rng: np.random.Generator,
    ) -> TrackerState:
        """The belief after one more view (the first when `state` is None).

        Args:
          state: the belief after the previous views, or None.
          observation: the new view.
          key: JAX key of the filter's draws.
          rng: numpy generator of the point subset.
        """
        view = view_data(observation, self.cfg, self.sensor, rng)
        if state is None:
            return self._initial(self.model, view, self.rotations, self._coarse, self._extent, key)
        return self._step(state, self.model, view, self.rotations, self._coarse, self._extent, key)

    def posterior(self, state: TrackerState) -> Posterior:
        """The belief as the factored scorer's rotation-set form, with the estimate."""
        w = np.exp(np.asarray(state.log_weights, np.float64))
        p = np.exp(np.asarray(state.log_rotation, np.float64))
        return Posterior(
            rotations=self._rotations_np,
            rotation_probs=p / p.sum(1, keepdims=True),
            translations=np.asarray(state.translations, np.float64),
            translation_weights=w / w.sum(),
            estimate=np.asarray(self._estimate(state, self.rotations), np.float64),
            grid_shape=self.cfg.rotations.shape,
            grid_steps=self._steps,
        )


def object_model(
    vertices: np.ndarray,
    faces: np.ndarray,
    cfg: TrackerConfig,
    sdf_field,
    seed: int = 0,
) -> ObjectModel:
    """The tracker's object model: the field and `cfg.model_points` surface points.

    Args:
      vertices: (v, 3) the model mesh (object frame).
      faces: (f, 3) its triangles.
      cfg: the tracker config.
      sdf_field: the mesh's `SignedDistanceField`.
      seed: seed of the surface sampling.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    points, _ = trimesh.sample.sample_surface(mesh, cfg.model_points, seed=seed)
    return ObjectModel(sdf=sdf_field, surface=jp.asarray(points, jp.float32))

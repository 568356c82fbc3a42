"""The tracker's own confidence: the visibility ratio of its estimate, what the VC policy reads.

The model is rendered at the tracker's estimate from the view's camera (the tracker's own scene of
its model on the table, no occluder: the tracker does not know where occluders are). Of the
pixels where the model should be seen, the ratio counts those where the sensor saw the object's
segment at the predicted depth (within `tolerance`):

    visibility = |{pixels predicted ∧ segmented ∧ |z_obs - z_pred| < tolerance}| / |{pixels predicted}|

It is low when the object is hidden (an occluder takes the pixels), when the estimate is off (the
predicted silhouette misses the observed one) and when the sensor has no measurement; it stays high
on a symmetric twin that looks the same, as the seed paper's estimator confidence can. Nothing here
reads the true pose or the true occlusion: the inputs are the observation and the estimate.
"""

import numpy as np

from taskpose_mjx.evaluation.perception.scene import OBJECT, ObservationScene
from taskpose_mjx.evaluation.perception.sensor import Observation


def visibility_ratio(
    observation: Observation,
    predicted_depth: np.ndarray,
    predicted_mask: np.ndarray,
    tolerance: float,
) -> float:
    """The ratio of the module docstring, 0 when the model would not be in view at all.

    Args:
      observation: the view as the sensor gave it (depth with 0 = no measurement, segment).
      predicted_depth: (H, W) the model's rendered z-depth at the estimate.
      predicted_mask: (H, W) bool, the model's rendered pixels at the estimate.
      tolerance: the depth agreement that counts as seen (m).
    """
    predicted = int(predicted_mask.sum())
    if predicted == 0:
        return 0.0
    seen = (
        predicted_mask
        & observation.mask
        & (observation.depth > 0)
        & (np.abs(observation.depth - predicted_depth) < tolerance)
    )
    return float(seen.sum()) / predicted


def tracker_confidence(
    model_scene: ObservationScene, observation: Observation, estimate: np.ndarray, tolerance: float
) -> float:
    """The visibility ratio of an estimate, rendering the tracker's model at it.

    Args:
      model_scene: a scene of the tracker's model mesh (its occluder never placed).
      observation: the view.
      estimate: (4, 4) the tracker's estimate (world frame).
      tolerance: the depth agreement that counts as seen (m).
    """
    model_scene.set_occluder(None)
    model_scene.set_object(estimate)
    depth, labels = model_scene.render(observation.camera, occluders=False)
    mask = labels == OBJECT
    return visibility_ratio(observation, depth, mask, tolerance)

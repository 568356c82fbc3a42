"""A simulated perception loop: rendered RGB-D views of a cluttered table, a sensor noise model and a
particle-filter pose tracker whose output the execute-or-wait policies read.

- `sensor`: the pinhole camera, the depth noise of a structured-light RGB-D sensor, back-projection.
- `scene`: the observation scene (table, object, box occluder, camera) rendered with MuJoCo, and
  the occluder placement that makes the first view 0 %, about 30 % or about 50 % occluded.
- `sdf`: the object model's signed distance field (point-cloud-utils, cached) and its JAX lookup.
- `likelihood`: the log-likelihood of pose hypotheses given one view (SDF and free-space terms).
- `tracker`: the Rao-Blackwellised particle filter (translation particles, each with a
  distribution over a rotation grid), updated view by view.
- `confidence`: the tracker's own visibility ratio, what the VC policy reads.
- `loop`: one trial, view by view: scene, observation, tracker update, confidence.
"""

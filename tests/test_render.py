"""Offscreen frames of one rollout show the scene.

MuJoCo picks its OpenGL backend when it is first imported, so the frames are rendered in a fresh
interpreter with `MUJOCO_GL` set (software OSMesa unless the environment names another backend; CI
installs Debian's `libosmesa6`). No skip: a machine without a GL backend fails this test.
"""

import os
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

SCRIPT = """
import sys
from taskpose_mjx.sim.render import render_rollout
from taskpose_mjx.sim.tasks import grasp
frames = render_rollout(grasp.default_config("mug"), [0, 0, 0, 0, 0, 0], sys.argv[1],
                        width=160, height=120, every=400)
print(len(frames))
"""


def test_render_rollout_writes_frames_of_the_scene(tmp_path):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    frames = sorted(tmp_path.glob("frame_*.png"))
    # 2,950 steps at the mug's 1 ms (docs/physics.md): every 400th and the last.
    want = [f"frame_{k:04d}.png" for k in (*range(0, 2950, 400), 2949)]
    assert [f.name for f in frames] == want
    assert "outcome 2 (success)" in (tmp_path / "outcome.txt").read_text()
    first, last = (matplotlib.image.imread(f)[..., :3] for f in (frames[0], frames[-1]))
    assert first.shape == (120, 160, 3)
    # Not blank: a lit table, a dark background and an orange mug in view.
    assert first.std() > 0.1
    orange = (
        (first[..., 0] > 0.6)
        & (first[..., 1] > 0.3)
        & (first[..., 1] < 0.75)
        & (first[..., 2] < 0.3)
    )
    assert orange.sum() > 50
    # The gripper moved and lifted the mug between the first frame and the last.
    assert np.abs(first - last).mean() > 0.005


@pytest.mark.slow  # 15 s on two idle cores
def test_ik_render_draws_the_cell_among_its_neighbours(tmp_path):
    """`taskpose-render task=ik` has its own picture: the cell's base pose from above."""
    from taskpose_mjx.sim import render
    from taskpose_mjx.sim.tasks import ik

    errors = render.planar_errors(t_limit=0.4, t_step=0.4, n_yaw=4)  # 36 cells around the cell
    paths = render.render_base_poses(
        ik.default_config("mug"), [0.4, 0.0, 0, 0, 0, 0], tmp_path, 600, 300, errors=errors
    )
    assert [p.name for p in paths] == ["base_poses.png"]
    image = matplotlib.image.imread(paths[0])
    assert image.shape[:2] == (300, 600) and image[..., :3].std() > 0.05
    # 0.4 m further from the table than planned: out of the arm's reach.
    assert "outcome 1 (failure)" in (tmp_path / "outcome.txt").read_text()

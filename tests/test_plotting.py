"""Each figure function renders a non-blank PNG of the expected size, and draws what it claims.

The inputs are small synthetic maps and histograms whose content is known, so that the checks can
look for the colours that must be there (green for successes, red for failures) and compare the
numbers a figure prints with numpy.
"""

import io
import math
import os
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from taskpose_mjx import plotting
from taskpose_mjx.core.acceptance_map import create_or_resume, iter_chunks, open_acceptance
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation import policies

DPI = 40
STEP = math.radians(15)
GRID = ErrorGrid((0.01, 0.01, 0.0), 0.01, (STEP, STEP, math.pi), STEP)  # (3, 3, 1, 3, 3, 24)
# A top-down tool pose over the object: tool z pointing down the object's -z.
T_OT = np.eye(4)
T_OT[:3, :3] = Rotation.from_euler("xyz", [math.pi, 0.0, math.pi / 2]).as_matrix()
T_OT[:3, 3] = [-0.05, 0.0, 0.06]


def _codes() -> np.ndarray:
    """Success near zero error, unstable further out, failure beyond; an invalid corner."""
    e = GRID.errors(np.arange(GRID.size)).reshape(*GRID.shape, 6)
    tilt = np.abs(e[..., 3]) + np.abs(e[..., 4])
    codes = np.where(tilt < 0.1, 2, np.where(tilt < 0.3, 3, 1)).astype(np.uint8)
    codes[np.abs(e[..., 5]) > 2.5] = 1
    codes[0, 0] = 4
    return codes


def _png(fig: Figure) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    buf.seek(0)
    return matplotlib.image.imread(buf)[..., :3]


def _check_image(fig: Figure, colours: tuple[str, ...] = ()) -> np.ndarray:
    """The PNG has the figure's size in pixels, is far from blank, and shows each colour."""
    image = _png(fig)
    w, h = np.round(fig.get_size_inches() * DPI).astype(int)
    assert image.shape == (h, w, 3)
    non_white = (image < 0.95).any(axis=-1).mean()
    assert non_white > 0.05
    quantised = np.round(image.reshape(-1, 3) * 32).astype(int)
    assert len(np.unique(quantised, axis=0)) > 20
    for colour in colours:
        near = np.abs(image - np.array(to_rgb(colour))).max(axis=-1) < 0.06
        assert near.sum() > 20, f"no {colour} in the figure"
    return image


def test_plot_acceptance_slices_from_an_array():
    fig = plotting.plot_acceptance_slices(_codes(), GRID, T_ot=T_OT, title="synthetic")
    assert isinstance(fig, Figure)
    w, h = fig.get_size_inches()
    assert (w, h) == pytest.approx((12.5, 3.6 * 3 + 0.6))  # centre, +tx, +ty
    c = plotting.OUTCOME_COLOURS
    _check_image(fig, (c[1], c[2], c[3]))


def test_plot_acceptance_slices_from_a_store_reads_its_tool_pose(tmp_path):
    amap = create_or_resume(tmp_path / "m.zarr", GRID, {"test": 1.0}, {"T_ot": T_OT.tolist()})
    codes = _codes()
    for chunk in iter_chunks(amap):
        amap.write_chunk(chunk, codes[amap.chunk_slices(chunk)])
    amap = open_acceptance(tmp_path / "m.zarr")
    fig = plotting.plot_acceptance_slices(amap, translations=[(0.0, 0.0, 0.0)], rz=0.0)
    # The gripper column is there because the store has T_ot: three axes, the last one 3-D.
    assert len(fig.axes) == 3 and fig.axes[2].name == "3d"
    _check_image(fig, (plotting.OUTCOME_COLOURS[2],))


def test_plot_acceptance_slices_without_tool_pose_has_two_columns():
    fig = plotting.plot_acceptance_slices(_codes(), GRID, translations=[(0.01, 0.0, 0.0)])
    assert [ax.name for ax in fig.axes] == ["rectilinear", "polar"]
    assert fig.get_size_inches()[0] == pytest.approx(8.5)
    _check_image(fig)


def test_plot_acceptance_slices_rejects_mismatched_input():
    with pytest.raises(ValueError, match="grid is required"):
        plotting.plot_acceptance_slices(_codes())
    with pytest.raises(ValueError, match="grid.shape"):
        plotting.plot_acceptance_slices(_codes()[:2], GRID)


def test_tool_poses_apply_the_inverse_error():
    # Cell of zero error: the nominal tool pose. Cell tx = +1 cm: the tool shifts by -1 cm.
    flat = np.ravel_multi_index(([1, 2], [1, 1], [0, 0], [1, 1], [1, 1], [12, 12]), GRID.shape)
    assert np.allclose(GRID.errors(flat)[:, [0, 5]], [[0, 0], [0.01, 0]])
    poses = plotting.tool_poses(GRID, T_OT, flat)
    assert np.allclose(poses[0], T_OT)
    assert np.allclose(poses[1][:3, 3], T_OT[:3, 3] - [0.01, 0, 0])
    # rz = 90 deg turns the tool about the object's z: its position rotates by -90 deg.
    flat = np.ravel_multi_index((1, 1, 0, 1, 1, 18), GRID.shape)
    assert GRID.errors([flat])[0, 5] == pytest.approx(math.pi / 2)
    p = plotting.tool_poses(GRID, T_OT, [flat])[0][:3, 3]
    assert np.allclose(p, [0.0, 0.05, 0.06], atol=1e-12)


def test_plot_error_space_splits_the_mass_by_acceptance():
    p = np.zeros(GRID.shape)
    p[1, 1, 0, 1, 1, 12] = 0.5  # zero error: accepted
    p[2, 0, 0, 0, 0, 0] = 0.3  # tilted by 15 deg about x and y: a failure
    acceptance = np.isin(_codes(), (2, 3))
    assert acceptance[1, 1, 0, 1, 1, 12] and not acceptance[2, 0, 0, 0, 0, 0]
    fig = plotting.plot_error_space(p, GRID, acceptance, title="two cells")
    title = fig.get_suptitle()
    assert "P(success) = 0.500" in title and "mass in the cells 0.800" in title
    c = plotting.OUTCOME_COLOURS
    _check_image(fig, (c[1], c[2]))
    assert fig.get_size_inches() == pytest.approx((13, 4.2))


def test_plot_error_space_without_acceptance_and_bad_shapes():
    p = np.full(GRID.shape, 1.0 / GRID.size)
    fig = plotting.plot_error_space(p, GRID)
    assert "P(success)" not in fig.get_suptitle()
    _check_image(fig)
    with pytest.raises(ValueError, match="p_cells"):
        plotting.plot_error_space(p[..., :3], GRID)
    with pytest.raises(ValueError, match="acceptance"):
        plotting.plot_error_space(p, GRID, np.ones((3, 3)))


def test_plot_success_curves():
    x = np.linspace(0, 0.02, 5)
    fig = plotting.plot_success_curves(x, {"narrow": 1 - x, "wide": 0.5 - 10 * x})
    assert [line.get_label() for line in fig.axes[0].lines] == ["narrow", "wide"]
    _check_image(fig)
    with pytest.raises(ValueError, match="thresholds"):
        plotting.plot_success_curves(x, {"short": x[:2]})
    with pytest.raises(ValueError):
        plotting.plot_success_curves(x, {})


def test_first_execution():
    assert policies.first_execution([0.1, 0.7, 0.9], 0.6) == 2
    assert policies.first_execution([0.1, 0.2], 0.6) == 0
    assert policies.first_execution([0.6], 0.6) == 1


def test_plot_decisions_marks_each_execution():
    scores = {
        "Ours": [0.2, 0.5, 0.7, 0.8],
        "GU": [0.01, 0.02, 0.3, 0.5],
        "VC": [0.5, 0.6, 0.8, 0.9],
        "BE": [1.0] * 4,
    }
    thresholds = {"Ours": 0.6, "GU": 0.05, "VC": 0.7, "BE": 0.0}
    fig = plotting.plot_decisions(scores, thresholds, {"Ours": 2, "VC": 1, "BE": 1, "GU": 3})
    texts = [t.get_text() for t in fig.axes[1].texts]
    assert texts == ["view 3, success", "view 3, unstable", "view 3, failure", "view 1, failure"]
    c = plotting.OUTCOME_COLOURS
    _check_image(fig, (c[1], c[2]))
    assert fig.get_size_inches() == pytest.approx((9, 6))


def test_plot_decisions_abandoned_and_bad_input():
    fig = plotting.plot_decisions({"Ours": [0.1, 0.2]}, {"Ours": 0.6})
    assert [t.get_text() for t in fig.axes[1].texts] == ["abandoned"]
    _check_image(fig)
    with pytest.raises(ValueError, match="view counts"):
        plotting.plot_decisions({"a": [0.1], "b": [0.1, 0.2]}, {"a": 0.5, "b": 0.5})
    with pytest.raises(ValueError, match="thresholds"):
        plotting.plot_decisions({"a": [0.1]}, {})


def test_plot_images():
    rng = np.random.default_rng(0)
    images = {"noise": rng.random((60, 80, 3)), "gradient": np.linspace(0, 1, 80 * 60 * 4)}
    images["gradient"] = images["gradient"].reshape(60, 80, 4)
    images["gradient"][..., 3] = 1.0
    fig = plotting.plot_images(images, title="two")
    assert [ax.get_title() for ax in fig.axes] == ["noise", "gradient"]
    _check_image(fig)
    assert fig.get_size_inches() == pytest.approx((9, 3.8))
    with pytest.raises(ValueError, match="image"):
        plotting.plot_images({"flat": np.zeros((4, 4))})


def test_figures_need_no_pyplot_and_no_display(tmp_path):
    # Built on Figure directly: no global figure manager, no GUI backend, under any MPLBACKEND;
    # the modules that save figures (the experiments, render) do not import pyplot either.
    script = (
        "import sys, numpy as np\n"
        "from taskpose_mjx import plotting\n"
        "from taskpose_mjx.evaluation import trials\n"
        "from taskpose_mjx.evaluation.experiments import grasp, ik\n"
        "from taskpose_mjx.sim import render\n"
        "fig = plotting.plot_success_curves([0, 1], {'a': [1, 0]})\n"
        "plotting.plot_trial(trials.make_trial('mug', 0.3, (0, 4, 5), trials.TrialConfig(views=2)))\n"
        f"fig.savefig({str(tmp_path / 'f.png')!r})\n"
        "print('matplotlib.pyplot' in sys.modules)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False"
    assert (tmp_path / "f.png").stat().st_size > 1000

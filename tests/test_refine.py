"""Tests of the refinement sweep against the analytic fake simulator of the sweep tests."""

import dataclasses
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr

from taskpose_mjx.cli import refine_shorthand
from taskpose_mjx.core import acceptance_map, multiscale
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.multiscale import RefineSpec
from taskpose_mjx.sim import refine
from taskpose_mjx.sim.refine import RefineConfig, SubcellDraws, run_refine
from taskpose_mjx.sim.sweep import run_sweep

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))
import test_sweep as fake  # noqa: E402  (the sweep tests' fake simulator)


def slice_grid() -> ErrorGrid:
    """tx, ty ±2 cm at 1 cm, rz periodic at 30°: 5 x 5 x 1 x 1 x 1 x 12 = 300 cells."""
    return ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.0, 0.0, np.pi), np.pi / 6)


REFINE = RefineConfig(enabled=True)
FAKE = fake.FakeConfig()


def refined(store, cfg=REFINE, sim_cfg=FAKE, grid=None):
    grid = slice_grid() if grid is None else grid
    return run_refine(store, grid, fake.FakeSimulator(sim_cfg), cfg, progress=False)


def finest_codes(store) -> tuple[np.ndarray, np.ndarray]:
    """The map's codes and the fake's true codes at every centre of the finest lattice."""
    amap = multiscale.open_multiscale(store)
    fine = amap.lattices[-1]
    index = np.stack(np.unravel_index(np.arange(fine.size), fine.shape), axis=-1)
    level, key = multiscale.descend(
        amap.grid.shape, amap.factors, amap.child_tables(), index, amap.depth, np
    )
    return amap.code_at(level, key), fake.fake_outcome(fine.centres(index))


def fake_cells(store, level: int, samples: int, seed: int, threshold: float = 0.01):
    """The independent count of one level's cells: the fake's codes at each cell's sub-cell
    draws, their majority (a tie to the lower code) and their success rate, by cell key."""
    amap = multiscale.open_multiscale(store)
    index = amap.cell_index(level)
    draws = SubcellDraws(amap.lattices[level], level, samples, seed)
    codes = fake.fake_outcome(draws.at(np.arange(len(index)), index), threshold)
    majority = np.array([np.bincount(c, minlength=5).argmax() for c in codes.T], np.uint8)
    return majority, np.isin(codes, (2, 3)).mean(0)


def assert_cells_are_the_fakes(store, samples: int, seed: int) -> None:
    """Every cell of every stored level holds the fake's majority code and rate at its draws."""
    amap = multiscale.open_multiscale(store)
    assert amap.complete == 1.0
    for level in range(amap.depth + 1):
        codes, rates = fake_cells(store, level, samples, seed)
        np.testing.assert_array_equal(amap.codes(level), codes)
        np.testing.assert_allclose(amap.rates(level), rates, atol=1e-3)


def test_refinement_reaches_the_fine_labels_with_fewer_simulations(tmp_path):
    summary = refined(tmp_path / "m.zarr")
    got, truth = finest_codes(tmp_path / "m.zarr")
    assert len(summary.levels) == 3 and summary.uniform_simulations == len(truth) == 19200
    assert np.mean(got == truth) >= 0.99
    assert summary.simulations * 3 < summary.uniform_simulations
    # Level 0 alone misjudges many fine cells: the refinement is what fixes them.
    coarse = multiscale.open_multiscale(tmp_path / "m.zarr")
    index = multiscale.finest_index(
        coarse.lattices[0],
        coarse.lattices[-1].centres(
            np.stack(np.unravel_index(np.arange(len(truth)), coarse.lattices[-1].shape), -1)
        ),
        np,
    )[0]
    level0 = coarse.codes(0)[np.ravel_multi_index(tuple(index.T), coarse.grid.shape)]
    assert np.mean(level0 == truth) < 0.95
    # The level-2 cells are the finest lattice's own: their codes are the fake's exactly.
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    centres = amap.lattices[2].centres(amap.cell_index(2))
    np.testing.assert_array_equal(amap.codes(2), fake.fake_outcome(centres))
    # Re-running finds everything done.
    again = refined(tmp_path / "m.zarr")
    assert not any(s.computed_now for s in again.levels)


def _hand_refine(store: Path, grid: ErrorGrid, parent: int, children: np.ndarray) -> None:
    """Adds by hand, with zarr alone, one refined level holding one block under `parent`."""
    (f,) = multiscale.level_factors(grid, RefineSpec(levels=1))
    group = zarr.open_group(store, mode="r+", use_consolidated=False)
    refine = group.create_group(multiscale.REFINE_GROUP)
    refine.attrs["factors"] = [list(f)]
    level = refine.create_group(multiscale.level_name(1))
    level.create_array("parent", shape=(1,), dtype="int64")[...] = [parent]
    level.create_array("outcome", shape=(1, children.size), dtype="uint8")[...] = children[None]
    level.create_array("done", shape=(1,), dtype="uint8", fill_value=0)
    level.attrs["chunks"] = 1


def _one_block_store(tmp_path, parent_idx) -> tuple[ErrorGrid, Path, np.ndarray, np.ndarray]:
    """The fake's slice swept, then one hand-built block under `parent_idx`: (grid, store, the
    level-0 codes, the block's codes), eight hand-picked children, mostly accepted."""
    grid, store = slice_grid(), tmp_path / "m.zarr"
    run_sweep(store, grid, fake.FakeSimulator(FAKE), progress=False)
    level0 = acceptance_map.open_acceptance(store).outcome[...]
    children = np.array([2, 1, 3, 2, 1, 2, 2, 3], np.uint8)
    _hand_refine(store, grid, int(np.ravel_multi_index(parent_idx, grid.shape)), children)
    return grid, store, level0, children


def test_a_store_with_one_refined_block_scores_each_sample_from_its_level(tmp_path):
    from taskpose_mjx.core.success_probability import success_probability

    # The parent at tx = 1 cm (the fake's edge) and rz = -pi (the periodic seam), a failure; its
    # eight children (halves of tx, ty, rz) hold mostly accepted codes, so a sample scored from
    # the wrong level shows.
    parent_idx = (3, 2, 0, 0, 0, 0)
    grid, store, level0, children = _one_block_store(tmp_path, parent_idx)
    assert level0[parent_idx] == 1
    rng = np.random.default_rng(4)
    centre = np.array([grid.axes[a][k] for a, k in enumerate(parent_idx)])
    errors = np.zeros((4000, 6))
    steps = np.array([0.01, 0.01, np.pi / 6])
    errors[:2000, [0, 1, 5]] = centre[[0, 1, 5]] + rng.uniform(-0.6, 0.6, (2000, 3)) * steps
    errors[2000:, [0, 1, 5]] = rng.uniform(-1, 1, (2000, 3)) * [0.024, 0.024, np.pi]
    errors[:, 5] = np.angle(np.exp(1j * errors[:, 5]))

    k = np.round((errors - np.asarray(grid.starts)) / np.asarray(grid.steps)).astype(int)
    k[:, 5] %= grid.shape[5]
    inside = np.all((k[:, :2] >= 0) & (k[:, :2] < 5), axis=1)
    k = np.clip(k, 0, np.asarray(grid.shape) - 1)
    in_parent = np.all(k == parent_idx, axis=1)
    assert in_parent.sum() > 1000 and (inside & ~in_parent).sum() > 2000

    def reference(done: bool, count_unstable: bool) -> np.ndarray:
        # Plain numpy: the level-0 cell by rounding; inside the parent, once its block is done,
        # the child on the error's side of the centre along tx, ty and rz (wrapped).
        d = np.angle(np.exp(1j * (errors - centre)))
        child = 4 * (d[:, 0] > 0) + 2 * (d[:, 1] > 0) + (d[:, 5] > 0)
        codes = np.where(in_parent & done, children[child], level0[tuple(k.T)])
        accepted = (codes == 2) | (count_unstable & (codes == 3))
        return np.where(inside, accepted, 0.0)

    samples = np.tile(np.eye(4), (len(errors), 1, 1))
    samples[:, :2, 3] = errors[:, :2]
    c, s = np.cos(errors[:, 5]), np.sin(errors[:, 5])
    samples[:, 0, 0], samples[:, 0, 1], samples[:, 1, 0], samples[:, 1, 1] = c, -s, s, c
    for done in (False, True):  # a block not flagged done is not read: its parent's code is
        if done:
            zarr.open_array(store / "refine" / "level_1" / "done", mode="r+")[0] = 1
        amap = multiscale.open_multiscale(store)
        for count_unstable in (True, False):
            expected = reference(done, count_unstable)
            acc = amap.acceptance(count_unstable=count_unstable)
            value, _, inside_got = acc.lookup(errors, np)
            np.testing.assert_array_equal(inside_got, inside)
            np.testing.assert_array_equal(np.where(inside, value, 0.0), expected)
            p = success_probability(acc, grid, np.eye(4), samples)
            np.testing.assert_allclose(float(p), expected.mean(), atol=1e-6)


def test_codes_of_cells_read_each_fine_cell_from_its_level(tmp_path):
    # The map's label of each cell of the level-1 lattice, as a brute force at that step is
    # compared with: inside the hand-built block its child's code, elsewhere the level-0 cell's.
    parent_idx = (1, 3, 0, 0, 0, 5)
    _, store, level0, children = _one_block_store(tmp_path, parent_idx)
    amap = multiscale.open_multiscale(store)
    (f,) = amap.factors
    fine = np.stack(np.unravel_index(np.arange(amap.lattices[1].size), amap.lattices[1].shape), -1)
    # Plain numpy: the parent by integer division; the child's place in C order of the split axes.
    parent = fine // np.asarray(f)
    local = fine - parent * np.asarray(f)
    split = [a for a in range(6) if f[a] > 1]
    child = np.ravel_multi_index(tuple(local[:, a] for a in split), [f[a] for a in split])
    in_block = np.all(parent == parent_idx, axis=1)
    expected = np.where(in_block, children[child], level0[tuple(parent.T)])
    assert in_block.sum() == 8 and len(np.unique(expected[in_block])) == 3
    level, codes = amap.codes_of_cells(fine)
    np.testing.assert_array_equal(codes, expected)
    np.testing.assert_array_equal(level, in_block.astype(int))
    level, codes = amap.codes_of_cells(np.array(parent_idx)[None], depth=0)
    assert level.tolist() == [0] and codes.tolist() == [level0[parent_idx]]
    with pytest.raises(ValueError, match="lattice"):
        amap.codes_of_cells(np.array([amap.lattices[1].shape]))
    with pytest.raises(ValueError, match="depth"):
        amap.codes_of_cells(fine, depth=2)


class SeamSimulator(fake.FakeSimulator):
    """Success where sin(rz) > 0 and |tx| <= 1 cm: an outcome boundary on the rz = ±pi seam."""

    def dispatch(self, errors):
        tx, rz = errors[:, 0], errors[:, 5]
        codes = np.where((np.sin(rz) > 1e-9) & (np.abs(tx) <= 0.01 + 1e-9), 2, 1)
        return lambda: codes.astype(np.uint8)


def test_the_periodic_seam_and_single_value_axes(tmp_path):
    grid = slice_grid()
    cfg = RefineConfig(enabled=True)
    run_refine(tmp_path / "m.zarr", grid, SeamSimulator(fake.FakeConfig()), cfg, progress=False)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    assert amap.factors[0] == (2, 2, 1, 1, 1, 2)  # tz, rx, ry hold one value: never split
    index = amap.cell_index(1)
    assert index[:, 2:5].max() == 0
    k = amap.lattices[1].shape[5]
    assert {0, 1, k - 2, k - 1} <= set(np.unique(index[:, 5]))  # blocks on both sides of the seam
    # Cell rz = -pi's children lie at -pi -/+ 7.5 degrees: the first one is rz = +172.5 degrees.
    centres = amap.lattices[1].centres(index)
    seam = index[:, 5] == 0
    assert np.allclose(centres[seam, 5], -np.pi - np.pi / 24)
    fine = amap.lattices[-1]
    index = np.stack(np.unravel_index(np.arange(fine.size), fine.shape), axis=-1)
    level, key = multiscale.descend(
        grid.shape, amap.factors, amap.child_tables(), index, amap.depth, np
    )
    sim = SeamSimulator(fake.FakeConfig())
    truth = sim.dispatch(fine.centres(index))()
    assert np.mean(amap.code_at(level, key) == truth) >= 0.99


def test_target_steps_stop_an_axis(tmp_path):
    cfg = RefineConfig(enabled=True, levels=3, r_target=np.pi / 12)
    refined(tmp_path / "m.zarr", cfg=cfg)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    assert [f[5] for f in amap.factors] == [2, 1, 1] and [f[0] for f in amap.factors] == [2, 2, 2]
    assert np.isclose(amap.lattices[-1].steps[5], np.pi / 12)
    assert np.isclose(amap.lattices[-1].steps[0], 0.00125)


def test_subcell_draws_are_stratified_seeded_and_a_function_of_the_cell():
    lattice = multiscale.Lattice.of_grid(slice_grid())
    draws = SubcellDraws(lattice, level=0, n=5, seed=7)
    flat = np.arange(lattice.size)
    errors = draws.errors(flat)
    assert errors.shape == (5, lattice.size, 6)
    again = SubcellDraws(lattice, level=0, n=5, seed=7).errors(flat[::-1][:40])
    np.testing.assert_array_equal(again, errors[:, flat[::-1][:40]])  # any batch, same draws
    other = SubcellDraws(lattice, level=0, n=5, seed=8).errors(flat)
    assert not np.allclose(other, errors)
    assert not np.allclose(SubcellDraws(lattice, 1, 5, 7).errors(flat), errors)
    centres = lattice.centres(np.stack(np.unravel_index(flat, lattice.shape), -1))
    offsets = (errors - centres) / np.asarray(lattice.steps)
    np.testing.assert_array_equal(offsets[..., 2:5], 0.0)  # single-value axes stay put
    for axis in (0, 1, 5):
        assert np.all(np.abs(offsets[..., axis]) <= 0.5)
        strata = np.sort(np.floor((offsets[..., axis] + 0.5) * 5), axis=0)
        np.testing.assert_array_equal(strata, np.arange(5)[:, None] * np.ones(lattice.size))


def test_subcell_rates_are_reproducible_by_seed(tmp_path):
    grid = slice_grid()
    lattice = multiscale.Lattice.of_grid(grid)

    def rates(name, seed, batch):
        sim = fake.FakeSimulator(fake.FakeConfig(sim=fake.FakeSimConfig(batch_size=batch)))
        draws = SubcellDraws(lattice, 0, 8, seed)
        run_sweep(tmp_path / name, grid, sim, cell_draws=draws, progress=False)
        return acceptance_map.open_acceptance(tmp_path / name).success_rate[...]

    a, b, c = rates("a.zarr", 3, 64), rates("b.zarr", 3, 17), rates("c.zarr", 4, 64)
    assert a.tobytes() == b.tobytes()
    mixed = (a > 0) & (a < 1)
    assert mixed.sum() > 10 and not np.array_equal(a, c)
    # Against an independent count: the fake's outcomes at the same draws.
    errors = SubcellDraws(lattice, 0, 8, 3).errors(np.arange(grid.size))
    expected = np.isin(fake.fake_outcome(errors), (2, 3)).mean(0).reshape(grid.shape)
    np.testing.assert_allclose(a, expected, atol=1e-3)


def test_refined_rates_are_reproducible_by_seed(tmp_path):
    def store(name, seed, batch):
        cfg = RefineConfig(enabled=True, levels=1, samples_per_cell=4, seed=seed)
        refined(tmp_path / name, cfg, fake.FakeConfig(sim=fake.FakeSimConfig(batch_size=batch)))
        return tmp_path / name

    a, b, c = store("a.zarr", 3, 64), store("b.zarr", 3, 17), store("c.zarr", 4, 64)
    assert _array_bytes(a) == _array_bytes(b)
    assert_cells_are_the_fakes(a, 4, seed=3)
    assert_cells_are_the_fakes(c, 4, seed=4)
    # The seed reaches the refined levels: seed 4's level-1 rates are not those of seed 3's draws.
    rates = multiscale.open_multiscale(c).rates(1)
    assert np.sum((rates > 0) & (rates < 1)) > 10
    assert not np.allclose(rates, fake_cells(c, 1, 4, seed=3)[1], atol=1e-3)


def test_soft_acceptance_scores_the_rates(tmp_path):
    from taskpose_mjx.core.success_probability import success_probability

    cfg = RefineConfig(enabled=True, levels=1, samples_per_cell=4)
    refined(tmp_path / "m.zarr", cfg=cfg, sim_cfg=fake.FakeConfig(threshold=0.012))
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    soft, hard = amap.acceptance(soft=True), amap.acceptance()
    rng = np.random.default_rng(0)
    samples = np.tile(np.eye(4), (500, 1, 1))
    samples[:, :2, 3] = rng.uniform(-0.025, 0.025, size=(500, 2))
    # rz off the exact centre: with an even factor a parent's centre is a tie between children.
    rz = rng.uniform(-0.2, 0.2, size=500)
    samples[:, 0, 0] = samples[:, 1, 1] = np.cos(rz)
    samples[:, 1, 0], samples[:, 0, 1] = np.sin(rz), -np.sin(rz)
    p_soft = float(success_probability(soft, amap.grid, np.eye(4), samples))
    p_hard = float(success_probability(hard, amap.grid, np.eye(4), samples))
    errors = np.concatenate([samples[:, :3, 3], np.zeros((500, 2)), rz[:, None]], 1)
    values, _, _ = soft.lookup(errors, np)
    assert np.isclose(p_soft, np.mean(values), atol=1e-6) and 0 < p_soft < 1
    assert p_soft != p_hard


def test_changed_refinement_is_refused_naming_the_difference(tmp_path):
    refined(tmp_path / "m.zarr", cfg=RefineConfig(enabled=True, levels=1))
    with pytest.raises(acceptance_map.AcceptanceMapError, match="levels: 1 -> 2"):
        refined(tmp_path / "m.zarr", cfg=RefineConfig(enabled=True, levels=2))


def test_refine_shorthand():
    assert refine_shorthand(["refine=true", "refine.levels=3", "x=1"]) == [
        "refine.enabled=true",
        "refine.levels=3",
        "x=1",
    ]


def _refine_script(store: Path, sleep: float) -> list[str]:
    code = (
        f"import sys; sys.path.insert(0, {str(TESTS)!r}); import test_refine as t; "
        "print('ready', flush=True); "
        f"t.refined({str(store)!r}, cfg=t.RefineConfig(enabled=True, samples_per_cell=2), "
        f"sim_cfg=t.fake.FakeConfig(sim=t.fake.FakeSimConfig(batch_size=64, sleep={sleep})))"
    )
    return [sys.executable, "-c", code]


def _array_bytes(store: Path) -> dict[str, bytes]:
    """Every file of the store but the root's and `refine`'s group metadata (wall times)."""
    groups = {store / "zarr.json", store / multiscale.REFINE_GROUP / "zarr.json"}
    return {
        str(p.relative_to(store)): p.read_bytes()
        for p in store.rglob("*")
        if p.is_file() and p not in groups
    }


def test_sigkill_during_refinement_then_resume_is_byte_identical(tmp_path):
    cfg = RefineConfig(enabled=True, samples_per_cell=2)
    slow = fake.FakeConfig(sim=fake.FakeSimConfig(batch_size=64, sleep=0.02))
    clean = tmp_path / "clean.zarr"
    refined(clean, cfg=cfg, sim_cfg=slow)
    # The bytes to reach are a right map: both levels, every cell the fake's at its draws.
    assert multiscale.open_multiscale(clean).depth == 2
    assert_cells_are_the_fakes(clean, 2, seed=0)
    expected = _array_bytes(clean)
    rng = random.Random(1)
    for run in range(2):
        store = tmp_path / f"killed{run}.zarr"
        proc = subprocess.Popen(_refine_script(store, sleep=0.02), stdout=subprocess.PIPE)
        assert proc.stdout.readline() == b"ready\n"
        level = store / multiscale.REFINE_GROUP / multiscale.level_name(1 + run)
        deadline = time.monotonic() + 180
        while not level.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.3))
        assert proc.poll() is None, "the refinement finished before the kill; raise the sleep"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        partial = multiscale.open_multiscale(store)
        assert partial.complete < 1.0
        refined(store, cfg=cfg, sim_cfg=dataclasses.replace(slow, sim=fake.FakeSimConfig(50, 0.02)))
        assert _array_bytes(store) == expected
        assert not list(store.rglob("*.partial")) and not list(store.rglob("*.creating"))


def test_axes_limit_which_axes_are_subdivided(tmp_path):
    cfg = RefineConfig(enabled=True, levels=1, axes=("tx", "rz"))
    refined(tmp_path / "m.zarr", cfg=cfg)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    assert amap.factors == ((2, 1, 1, 1, 1, 2),)
    with pytest.raises(ValueError, match="refine.axes"):
        RefineConfig(axes=("tx", "yaw"))


@pytest.mark.slow  # a native pool: about a minute on a loaded 2-core machine
def test_refine_from_the_command_line_prints_levels_and_resumes(tmp_path):
    args = [
        "sim=native", "progress=false", "grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]",
        f"grid.r_step={np.pi / 6}", "refine=true", "refine.levels=1", "store=m.zarr",
    ]  # fmt: skip
    code = "import sys; from taskpose_mjx.cli import sweep_main; sweep_main()"

    def sweep():
        command = [sys.executable, "-c", code, *args]
        return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)

    proc = sweep()
    assert proc.returncode == 0, proc.stderr
    assert "level 0: 12 cells, level 1:" in proc.stdout
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    assert amap.depth == 1 and amap.factors == ((1, 1, 1, 1, 1, 2),) and amap.complete == 1.0
    before = _array_bytes(tmp_path / "m.zarr")
    again = sweep()
    assert again.returncode == 0 and _array_bytes(tmp_path / "m.zarr") == before


def test_score_reads_a_refined_store_hard_and_soft(tmp_path, capsys):
    from taskpose_mjx.cli import score_main
    from taskpose_mjx.core.success_probability import success_probability

    cfg = RefineConfig(enabled=True, levels=1, samples_per_cell=3)
    refined(tmp_path / "m.zarr", cfg=cfg, sim_cfg=fake.FakeConfig(threshold=0.012))
    rng = np.random.default_rng(2)
    samples = np.tile(np.eye(4), (400, 1, 1))
    samples[:, :2, 3] = rng.uniform(-0.02, 0.02, size=(400, 2))
    np.savez(tmp_path / "d.npz", estimate=np.eye(4), samples=samples)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    for flags, acceptance in (([], amap.acceptance()), (["--soft"], amap.acceptance(soft=True))):
        score_main([str(tmp_path / "m.zarr"), str(tmp_path / "d.npz"), *flags])
        expected = float(success_probability(acceptance, amap.grid, np.eye(4), samples))
        assert capsys.readouterr().out.strip() == f"P(success) = {expected:.4f}"


def test_the_same_bytes_whatever_the_batch_size(tmp_path):
    # A batch larger than a chunk of blocks (a GPU's) packs several chunks into one call.
    cfg = RefineConfig(enabled=True, samples_per_cell=2)
    refined(tmp_path / "a.zarr", cfg=cfg)
    big = fake.FakeConfig(sim=fake.FakeSimConfig(batch_size=4096))
    refined(tmp_path / "b.zarr", cfg=cfg, sim_cfg=big)
    assert _array_bytes(tmp_path / "a.zarr") == _array_bytes(tmp_path / "b.zarr")


def test_counts_from_the_done_flags_are_the_cells_of_a_partly_computed_store(tmp_path, monkeypatch):
    # Chunks of 16 blocks, so that each level spans many; uncertain cells looked for 97 at a
    # time; ry reaches ±90°, so that the children of its edge cells beyond ±90° are unreachable.
    monkeypatch.setattr(refine, "CHUNK_CELLS", 256)
    monkeypatch.setattr(refine, "UNCERTAIN_BATCH", 97)
    grid = ErrorGrid((0.01, 0.0, 0.01), 0.01, (0.0, np.pi / 2, np.pi), np.pi / 4)
    store = tmp_path / "m.zarr"
    refined(store, grid=grid)
    # As a run stopped mid-level leaves level 2: chunks never written (flag and codes absent) and
    # chunks whose codes were written but not their flag.
    level2 = store / multiscale.REFINE_GROUP / multiscale.level_name(2)
    group = acceptance_map._open_group(store, writable=True)["refine/level_2"]
    chunks = group.attrs["chunks"]
    lost, unflagged = np.split(np.random.default_rng(0).permutation(chunks)[: chunks // 2], [9])
    for c in lost:
        (level2 / "done" / "c" / str(c)).unlink()
        (level2 / "outcome" / "c" / str(c) / "0").unlink()
    group["done"].oindex[unflagged] = 0
    amap, ref = multiscale.open_multiscale(store), multiscale.open_multiscale(store)
    summary = refine._summary(amap, [0, 0, 0], 1, 0.0, amap.lattices[-1])
    for level in range(3):
        index = ref.cell_index(level)
        reach = ~multiscale.unreachable(ref.lattices[level], index)
        if level == 0:
            done = ref.done_cells(0)
        else:  # every flag read through zarr, each chunk's cells after it
            g = ref.level_group(level)
            flags = g["done"][...].astype(bool)[: g.attrs["chunks"]]
            np.testing.assert_array_equal(amap.done_flags(level), flags)
            done = np.repeat(flags, g["outcome"].chunks[0] * g["outcome"].shape[1])[: len(reach)]
        counts = amap.level_counts(level)
        assert counts == multiscale.LevelCounts(
            len(reach), int(done.sum()), int(reach.sum()), int((reach & done).sum())
        )
        np.testing.assert_array_equal(amap.done_cells(level), done)
        np.testing.assert_array_equal(
            amap.code_counts(level), np.bincount(ref.codes(level), minlength=5)
        )
        keys = np.random.default_rng(level).permutation(len(index))[: len(index) // 3]
        np.testing.assert_array_equal(amap.cell_index(level, keys), index[keys])
        s = summary.levels[level]
        assert (s.cells, s.simulated) == (len(reach), reach.sum())
        assert s.simulations == (reach & done).sum() and s.complete == done.mean()
    # The blocks chosen 97 cells at a time are those all cells at once choose.
    monkeypatch.setattr(refine, "UNCERTAIN_BATCH", 1 << 30)
    for level in (0, 1):
        found = refine.uncertain_cells(ref, level, ref.factors[level])
        np.testing.assert_array_equal(found, ref.parents(level + 1))
    # The store is what it should be to test this: unreachable cells, a level partly computed,
    # and the chunks missing from the store found by listing it (not by reading every chunk): a
    # flag of 0 is not stored either (zarr drops a chunk of fill values).
    assert 0 < counts.reachable_computed < counts.reachable < counts.cells
    every = set(range(chunks))
    assert set(multiscale.stored_chunks(group["outcome"])) == every - set(lost)
    assert set(multiscale.stored_chunks(group["done"])) == every - set(lost) - set(unflagged)


def _neighbour_disagreement(codes: np.ndarray, periodic) -> np.ndarray:
    """Bool over a level-0 grid of codes: a face neighbour along a split axis has another code."""
    out = np.zeros(codes.shape, bool)
    for axis, k in enumerate(codes.shape):
        if k == 1:
            continue
        for step in (-1, 1):
            other = np.roll(codes, -step, axis=axis)
            valid = np.ones(codes.shape, bool)
            if not periodic[axis]:  # np.roll wraps: drop the wrapped face
                edge = [slice(None)] * codes.ndim
                edge[axis] = -1 if step == 1 else 0
                valid[tuple(edge)] = False
            out |= valid & (other != codes)
    return out


def test_where_failure_meets_invalid_is_not_refined(tmp_path):
    # tz and ry reach the fake's invalid region (tz < -5 mm, ry > 0.1), tx and rz its successes.
    grid = ErrorGrid((0.02, 0.0, 0.01), 0.01, (0.0, np.pi / 12, np.pi), np.pi / 12)
    refined(tmp_path / "m.zarr", cfg=RefineConfig(enabled=True, levels=1), grid=grid)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    codes = amap.codes(0).reshape(grid.shape)
    periodic = amap.lattices[0].periodic
    merged = np.where(codes == 4, 1, codes)  # invalid counted as failure
    expected = np.flatnonzero(_neighbour_disagreement(merged, periodic))
    np.testing.assert_array_equal(amap.parents(1), expected)
    # The grid has what the rule is about: failures beside invalid cells, and only those are
    # left out (every raw disagreement not refined is one of failure against invalid).
    raw = _neighbour_disagreement(codes, periodic)
    left_out = raw.ravel() & ~np.isin(np.arange(codes.size), expected)
    assert left_out.sum() > 0 and set(np.unique(codes.ravel()[left_out])) <= {1, 4}
    assert {1, 2, 4} <= set(np.unique(codes))


def test_with_draws_a_cell_beside_a_successful_draw_is_refined(tmp_path):
    # Two draws per cell: a cell with one successful draw has a failing majority code (a tie goes
    # to the lower code), so only the draws' rule looks beside it, as a centre's success would.
    cfg = RefineConfig(enabled=True, levels=1, samples_per_cell=2)
    refined(tmp_path / "m.zarr", cfg=cfg)
    amap = multiscale.open_multiscale(tmp_path / "m.zarr")
    grid, periodic = amap.grid, amap.lattices[0].periodic
    codes, rates = fake_cells(tmp_path / "m.zarr", 0, 2, cfg.seed)
    codes, rates = np.where(codes == 4, 1, codes).reshape(grid.shape), rates.reshape(grid.shape)
    mixed = (rates > 0) & (rates < 1)
    by_codes = mixed | _neighbour_disagreement(codes, periodic)
    expected = by_codes | _neighbour_disagreement(rates > 0, periodic)
    np.testing.assert_array_equal(amap.parents(1), np.flatnonzero(expected))
    # The grid has what the rule is about: cells refined only because a neighbour has a
    # successful draw and they have none (or the other way round).
    assert (expected & ~by_codes).sum() > 0 and mixed.sum() > 0

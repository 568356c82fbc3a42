"""Tests of the sweep runner against an analytic fake simulator (and, when present, the native grasp)."""

import contextlib
import dataclasses
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from taskpose_mjx.core import acceptance_map, store_config
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim.sweep import (
    RandomizeConfig,
    SweepInterrupted,
    SweepStalledError,
    majority_code,
    outcome_config,
    physics_draws,
    run_sweep,
)

TESTS = Path(__file__).parent


def tiny_grid() -> ErrorGrid:
    """5 x 5 x 3 x 1 x 3 x 30 = 6750 cells; rz is periodic at 12°."""
    return ErrorGrid((0.02, 0.02, 0.01), 0.01, (0.0, np.pi / 15, np.pi), np.pi / 15)


def fake_outcome(errors: np.ndarray, threshold: float = 0.01) -> np.ndarray:
    """Analytic stand-in for a grasp: codes from the error alone (the independent reference)."""
    tx, ty, tz, _, ry, rz = np.moveaxis(np.asarray(errors), -1, 0)
    near = (np.abs(tx) <= threshold + 1e-9) & (np.abs(ty) <= 0.02 + 1e-9)
    turn = np.abs(np.angle(np.exp(1j * rz)))  # wrapped |rz|
    codes = np.full(tx.shape, Outcome.FAILURE, np.uint8)
    codes[near & (turn <= 0.5)] = Outcome.SUCCESS
    codes[near & (turn > 0.5) & (turn <= 1.0)] = Outcome.UNSTABLE
    codes[(tz < -0.005) & (ry > 0.1)] = Outcome.INVALID
    return codes


@dataclasses.dataclass(frozen=True)
class FakeSimConfig:
    batch_size: int = 64
    sleep: float = 0.0


@dataclasses.dataclass(frozen=True)
class FakeConfig:
    task: str = "fake"
    threshold: float = 0.01
    sim: FakeSimConfig = FakeSimConfig()


class FakeSimulator:
    """The `Simulator` protocol over `fake_outcome`, with an optional sleep per batch."""

    def __init__(self, cfg: FakeConfig):
        self.cfg = cfg
        self.config = cfg
        self.batch_size = cfg.sim.batch_size
        self.steps_per_cell = 100
        self.batches = 0

    def dispatch(self, errors: np.ndarray):
        assert errors.shape == (self.batch_size, 6)
        self.batches += 1
        codes = fake_outcome(errors, self.cfg.threshold)

        def thunk() -> np.ndarray:
            time.sleep(self.cfg.sim.sleep)
            return codes

        return thunk

    def metadata(self) -> dict:
        return {
            "task": {"name": "fake"},
            "object": {"name": "box", "mesh_hash": "0" * 64, "mass": 0.411},
            "gripper": {"name": "parallel"},
            "T_ot": np.eye(4).tolist(),
            "sim": {"backend": "fake"},
        }

    def close(self) -> None:
        pass


def sweep(store, grid=None, cfg=FakeConfig()):
    grid = tiny_grid() if grid is None else grid
    sim = FakeSimulator(cfg)
    return run_sweep(store, grid, sim, progress=False), sim


def reference(grid: ErrorGrid) -> np.ndarray:
    return fake_outcome(grid.errors(np.arange(grid.size))).reshape(grid.shape)


def test_sweep_writes_every_cell_with_its_code(tmp_path):
    grid = tiny_grid()
    summary, sim = sweep(tmp_path / "m.zarr")
    amap = acceptance_map.open_acceptance(tmp_path / "m.zarr")
    np.testing.assert_array_equal(amap.outcome[...], reference(grid))
    assert amap.complete == 1.0
    assert sim.batches == -(-grid.size // 64)  # the last batch padded, none extra
    counts = np.bincount(reference(grid).ravel(), minlength=5)
    assert (summary.success, summary.unstable, summary.failure, summary.invalid) == tuple(
        counts[[2, 3, 1, 4]]
    )
    assert summary.cells == summary.computed == grid.size and summary.not_computed == 0
    assert amap.attrs["summary"] == dataclasses.asdict(summary)


def test_resume_skips_finished_chunks_and_allows_another_batch_size(tmp_path):
    grid = tiny_grid()
    store = tmp_path / "m.zarr"
    sweep(store)
    amap = acceptance_map.open_acceptance(store)
    # Forget two chunks as a crash would (flag never written), then resume with another batch size.
    writable = acceptance_map.create_or_resume(
        store, grid, outcome_config(grid, FakeConfig()), FakeSimulator(FakeConfig()).metadata()
    )
    writable.done[1, 0, 0] = 0
    writable.done[4, 0, 0] = 0
    summary, _ = sweep(store, cfg=FakeConfig(sim=FakeSimConfig(batch_size=7)))
    cells = sum(
        np.prod([s.stop - s.start for s in amap.chunk_slices(c)]) for c in [(1, 0, 0), (4, 0, 0)]
    )
    assert summary.computed == cells
    np.testing.assert_array_equal(
        acceptance_map.open_acceptance(store).outcome[...], reference(grid)
    )
    finished = acceptance_map.open_acceptance(store).attrs["summary"]
    assert sweep(store)[0].computed == 0
    assert acceptance_map.open_acceptance(store).attrs["summary"] == finished


def test_same_config_gives_the_same_bytes(tmp_path):
    def outcome_bytes(store: Path) -> dict[str, bytes]:
        root = store / "outcome"
        return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}

    sweep(tmp_path / "a.zarr")
    sweep(tmp_path / "b.zarr", cfg=FakeConfig(sim=FakeSimConfig(batch_size=100)))
    a, b = outcome_bytes(tmp_path / "a.zarr"), outcome_bytes(tmp_path / "b.zarr")
    assert len(a) > 1 and a == b


def test_changed_grid_is_refused_naming_both_hashes_and_the_difference(tmp_path):
    store = tmp_path / "m.zarr"
    sweep(store)
    old = acceptance_map.open_acceptance(store).attrs["config_hash"]
    other = ErrorGrid((0.02, 0.02, 0.01), 0.005, (0.0, np.pi / 15, np.pi), np.pi / 15)
    with pytest.raises(acceptance_map.AcceptanceMapError) as info:
        sweep(store, grid=other)
    new = store_config.config_hash(outcome_config(other, FakeConfig()))
    message = str(info.value)
    assert old in message and new in message and old != new
    assert "grid.t_step: 0.01 -> 0.005" in message


def test_changed_task_setting_is_refused(tmp_path):
    store = tmp_path / "m.zarr"
    sweep(store)
    with pytest.raises(
        acceptance_map.AcceptanceMapError, match=r"run\): threshold: 0\.01 -> 0\.02"
    ):
        sweep(store, cfg=FakeConfig(threshold=0.02))


def _sweep_script(store: Path, sleep: float) -> list[str]:
    code = (
        f"import sys; sys.path.insert(0, {str(TESTS)!r}); import test_sweep as t; "
        "print('ready', flush=True); "
        f"t.sweep({str(store)!r}, cfg=t.FakeConfig(sim=t.FakeSimConfig(batch_size=50, sleep={sleep})))"
    )
    return [sys.executable, "-c", code]


def test_sigkill_at_random_points_then_resume_is_byte_identical(tmp_path):
    clean = tmp_path / "clean.zarr"
    sweep(clean)
    expected = acceptance_map.open_acceptance(clean).outcome[...]
    rng = random.Random(0)
    for run in range(3):
        store = tmp_path / f"killed{run}.zarr"
        kills = 0
        for _ in range(1 if run < 2 else 2):  # the last run is killed twice, resuming in between
            proc = subprocess.Popen(_sweep_script(store, sleep=0.01), stdout=subprocess.PIPE)
            assert proc.stdout.readline() == b"ready\n"  # imports done: the sweep starts now
            # Kill at a random point of the sweep itself: on a loaded machine creating the store
            # can take longer than the whole random wait.
            deadline = time.monotonic() + 120
            while not (store / "zarr.json").exists() and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(rng.uniform(0.05, 1.2))
            killed = proc.poll() is None
            if killed:
                os.kill(proc.pid, signal.SIGKILL)
                kills += 1
            proc.wait()
        assert kills >= 1, "the sweep finished before any kill; raise the sleep"
        partial = acceptance_map.open_acceptance(store)
        if killed:
            assert partial.complete < 1.0
        # A kill leaves each cell either unwritten or final, and every flagged chunk complete.
        assert np.all((partial.outcome[...] == 0) | (partial.outcome[...] == expected))
        for chunk in zip(*np.nonzero(partial.done_chunks()), strict=True):
            slices = partial.chunk_slices(chunk)
            np.testing.assert_array_equal(partial.outcome[slices], expected[slices])
        sweep(store, cfg=FakeConfig(sim=FakeSimConfig(batch_size=50, sleep=0.01)))  # resume
        resumed = acceptance_map.open_acceptance(store)
        assert resumed.complete == 1.0
        assert resumed.outcome[...].tobytes() == expected.tobytes()
        assert not list(store.rglob("*.partial"))


class StallingSimulator(FakeSimulator):
    """A fake whose thunk of batch `stall_at` never returns (until `release` is set)."""

    def __init__(self, cfg: FakeConfig, stall_at: int, release: threading.Event):
        super().__init__(cfg)
        self.stall_at, self.release = stall_at, release

    def dispatch(self, errors: np.ndarray):
        thunk = super().dispatch(errors)
        if self.batches - 1 != self.stall_at:
            return thunk

        def stalled() -> np.ndarray:
            # Bounded only so that a broken watchdog fails this test instead of hanging it.
            self.release.wait(60)
            return thunk()

        return stalled


@pytest.fixture
def release():
    event = threading.Event()
    yield event
    event.set()  # lets the abandoned collect thread end


def test_stalled_batch_raises_naming_it_and_keeps_the_completed_chunks(tmp_path, release):
    grid, store = tiny_grid(), tmp_path / "m.zarr"
    sim = StallingSimulator(FakeConfig(), stall_at=45, release=release)
    with pytest.raises(SweepStalledError) as info:
        run_sweep(store, grid, sim, progress=False, collect_timeout_s=0.5)
    # Batches of 64 cells in chunk order, chunks of 1350: batch 45 starts at cell 2880, in chunk
    # (2, 0, 0); the 2880 cells before it fill chunks 0 and 1 and 180 cells of chunk 2.
    e = info.value
    assert (e.batch, e.first_cell, e.chunk, e.saved_chunks) == (45, 2880, (2, 0, 0), 2)
    message = str(e)
    assert "batch 45 " in message and "cell 2880" in message and "chunk (2, 0, 0)" in message
    assert "collect_timeout_s=0.5 s" in message and "2700 of 6750 cells" in message
    assert "re-running the same command resumes" in message
    assert sim.batches == 47  # the stalled batch and the one in flight behind it, no more
    # The store, reopened: chunks 0 and 1 are written and flagged, nothing else is.
    expected = reference(grid)
    amap = acceptance_map.open_acceptance(store)
    np.testing.assert_array_equal(amap.done_chunks().ravel(), [1, 1, 0, 0, 0])
    np.testing.assert_array_equal(amap.outcome[:2], expected[:2])
    assert not amap.outcome[2:].any()
    # Re-running resumes after them and completes the same map as an uninterrupted sweep.
    summary, _ = sweep(store)
    assert summary.computed == grid.size - 2700
    np.testing.assert_array_equal(acceptance_map.open_acceptance(store).outcome[...], expected)


def test_stalled_draw_is_named_in_robustness_mode(tmp_path, release):
    r = RandomizeConfig(n=2, seed=0, fields=("threshold",))
    configs, _ = physics_draws(FakeConfig(), r)
    sims = [FakeSimulator(configs[0]), StallingSimulator(configs[1], stall_at=0, release=release)]
    with pytest.raises(SweepStalledError, match=r"batch 0 .*physics draw 1\) stalled"):
        run_sweep(
            tmp_path / "r.zarr",
            tiny_grid(),
            sims,
            randomize=r,
            progress=False,
            collect_timeout_s=0.2,
        )


def test_collect_timeout_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="collect_timeout_s must be positive"):
        run_sweep(
            tmp_path / "m.zarr",
            tiny_grid(),
            FakeSimulator(FakeConfig()),
            progress=False,
            collect_timeout_s=0,
        )


def test_a_thunk_error_reaches_the_caller(tmp_path):
    class Failing(FakeSimulator):
        def dispatch(self, errors):
            def thunk():
                raise RuntimeError("device lost")

            return thunk

    with pytest.raises(RuntimeError, match="device lost"):
        run_sweep(tmp_path / "m.zarr", tiny_grid(), Failing(FakeConfig()), progress=False)


# Three MJX jax batches of 256 (the batch size that deadlocked jaxlib's LAPACK before the
# slicing) and 100 native cells: 6 min on two cores.
@pytest.mark.slow
def test_mjx_jax_sweep_of_three_batches_of_256_completes_on_the_cpu(tmp_path):
    """Batches of 256 cracker-box cells used to deadlock jaxlib's batched Cholesky on the CPU."""
    import jax
    import mujoco

    from taskpose_mjx.sim import boundary, objects
    from taskpose_mjx.sim.scenes.grasp import build_model
    from taskpose_mjx.sim.tasks import grasp, grasp_mjx, grasp_native

    assert jax.default_backend() == "cpu"
    cfg = grasp.default_config("cracker_box")
    sim_cfg = dataclasses.replace(cfg.sim, backend="mjx", impl="jax", batch_size=256)
    cfg = dataclasses.replace(cfg, sim=sim_cfg)
    # tx ±1 cm, rx and ry ±15°, rz all round at 15°: 3 x 3 x 3 x 24 = 648 cells, three batches.
    grid = ErrorGrid((0.01, 0.0, 0.0), 0.01, (np.pi / 12, np.pi / 12, np.pi), np.pi / 12)
    obj = objects.load_object(cfg.object)
    sim = grasp_mjx.make_simulator(cfg, obj)
    m = build_model(obj, cfg.gripper, cfg.sim)
    assert sim.slice_size <= boundary.lapack_inline_batch(m.nv) < 256  # the regime that hung
    # The watchdog turns a deadlock into a failure here instead of a hung test run.
    summary = run_sweep(tmp_path / "m.zarr", grid, sim, progress=False, collect_timeout_s=600)
    amap = acceptance_map.open_acceptance(tmp_path / "m.zarr")
    assert summary.computed == grid.size == 648 and amap.complete == 1.0
    outcome = amap.outcome[...].ravel()
    # The independent reference: native MuJoCo on 100 of the cells.
    cells = np.random.default_rng(0).choice(grid.size, 100, replace=False)
    params = grasp_native.native_params(cfg, m, obj.T_og)
    native = grasp_native.run_cells(
        m, mujoco.MjData(m), grasp_native.tool_poses(grid.errors(cells), params), params
    )
    print(
        "native", np.bincount(native, minlength=5), "mjx", np.bincount(outcome[cells], minlength=5)
    )
    assert len(np.unique(native)) >= 2 and np.mean(outcome[cells] == native) >= 0.9


def test_physics_draws_are_seeded_and_start_with_the_nominal_config():
    r = RandomizeConfig(n=4, seed=3, spread=0.5, fields=("threshold", "sim.sleep"))
    configs, values = physics_draws(FakeConfig(), r)
    assert configs[0] == FakeConfig() and values[0] == {"threshold": 0.01, "sim.sleep": 0.0}
    assert physics_draws(FakeConfig(), r) == (configs, values)
    thresholds = [c.threshold for c in configs[1:]]
    assert len(set(thresholds)) == 3 and all(0.005 <= t <= 0.015 for t in thresholds)
    assert [v["threshold"] for v in values] == [c.threshold for c in configs]
    with pytest.raises(ValueError, match="'thresh' is not a field"):
        physics_draws(FakeConfig(), RandomizeConfig(n=2, fields=("thresh",)))
    with pytest.raises(ValueError, match="not a number"):
        physics_draws(FakeConfig(), RandomizeConfig(n=2, fields=("task",)))


def test_majority_code_breaks_ties_towards_the_lower_code():
    codes = np.array([[2, 2, 1, 4], [2, 3, 3, 4], [1, 3, 1, 3], [1, 2, 3, 3]])
    np.testing.assert_array_equal(majority_code(codes), [1, 2, 1, 3])


def test_robustness_mode_writes_majority_code_and_success_rate(tmp_path):
    from scipy import stats

    grid = tiny_grid()
    r = RandomizeConfig(n=5, seed=1, spread=0.9, fields=("threshold",))
    configs, values = physics_draws(FakeConfig(), r)
    sims = [FakeSimulator(c) for c in configs]
    run_sweep(tmp_path / "r.zarr", grid, sims, randomize=r, progress=False)
    amap = acceptance_map.open_acceptance(tmp_path / "r.zarr")
    errors = grid.errors(np.arange(grid.size))
    codes = np.stack([fake_outcome(errors, c.threshold) for c in configs])
    rate = np.isin(codes, (2, 3)).mean(0).reshape(grid.shape)
    assert amap.success_rate.dtype == np.float16
    np.testing.assert_allclose(amap.success_rate[...], rate, atol=1e-3)
    assert 0 < np.mean((rate > 0) & (rate < 1))  # the draws disagree on some cells
    mode = stats.mode(codes, axis=0, keepdims=False).mode  # the smallest of tied modes
    np.testing.assert_array_equal(amap.outcome[...], mode.reshape(grid.shape))
    assert amap.attrs["randomize"]["draws"] == values
    with pytest.raises(acceptance_map.AcceptanceMapError, match="randomize"):
        sweep(tmp_path / "r.zarr")  # the nominal-only sweep has another config hash


def test_ctrl_c_keeps_every_finished_chunk_and_the_summary_counts_saved_cells(tmp_path):
    grid, store = tiny_grid(), tmp_path / "m.zarr"
    sim = FakeSimulator(FakeConfig(sim=FakeSimConfig(batch_size=50, sleep=0.05)))
    stop = threading.Event()

    def interrupt_after_the_first_chunk() -> None:  # Ctrl-C, as the terminal sends it
        while not stop.wait(0.01):
            with contextlib.suppress(Exception):  # not created yet
                if acceptance_map.open_acceptance(store).done_chunks().any():
                    os.kill(os.getpid(), signal.SIGINT)
                    return

    watcher = threading.Thread(target=interrupt_after_the_first_chunk, daemon=True)
    watcher.start()
    try:
        with pytest.raises(SweepInterrupted) as info:
            run_sweep(store, grid, sim, progress=False)
    finally:
        stop.set()
        watcher.join()
    amap = acceptance_map.open_acceptance(store)
    done = amap.done_chunks().ravel()
    saved = int(done.sum()) * 1350  # chunks of 1350 cells, written in order
    assert 0 < saved < grid.size and info.value.saved_cells == saved
    assert str(info.value).startswith(f"interrupted: {saved} of {grid.size} cells are saved")
    assert amap.attrs["summary"]["computed"] == saved
    expected = reference(grid)
    n = int(done.sum())
    np.testing.assert_array_equal(amap.outcome[:n], expected[:n])
    assert not amap.outcome[n:].any()  # nothing half written
    summary, _ = sweep(store, cfg=sim.cfg)  # the same command resumes
    assert summary.computed == grid.size - saved
    np.testing.assert_array_equal(acceptance_map.open_acceptance(store).outcome[...], expected)

"""The wheel carries conf/ and assets/ as `taskpose_mjx.conf` and `taskpose_mjx.assets`: built,
installed into a fresh folder and run from another, it sweeps and scores without the repository."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run(command, capture_output=True, text=True, timeout=600, **kwargs)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_wheel_installs_and_sweeps_from_another_folder(tmp_path):
    # Built from a copy of the sources: an in-tree build would leave build/ behind, whose stale
    # files a later wheel would pick up.
    source = tmp_path / "source"
    skip = (".git", ".venv", "build", "*.egg-info", "maps", "results", "notebooks", "docs")
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*skip, "__pycache__", ".*_cache"))
    wheel = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist")]
    run([*wheel, str(source)])
    (wheel,) = (tmp_path / "dist").glob("taskpose_mjx-*.whl")
    site = tmp_path / "site"
    run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(site),
            str(wheel),
        ]
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    where = (
        "import importlib.resources as r, taskpose_mjx, taskpose_mjx.conf, taskpose_mjx.assets; "
        "print(taskpose_mjx.__file__, taskpose_mjx.conf.__file__, taskpose_mjx.assets.__file__, "
        "r.files('taskpose_mjx.conf').joinpath('grid/quickstart.yaml').is_file(), "
        "r.files('taskpose_mjx.assets').joinpath('gripper_2f85.xml').is_file())"
    )
    files = run([sys.executable, "-c", where], cwd=elsewhere, env=env).stdout.split()
    assert all(f.startswith(str(site)) for f in files[:3]), (
        files
    )  # the installed copy, not the repo
    assert files[3:] == ["True", "True"]
    sweep = [
        sys.executable, "-c", "from taskpose_mjx.cli import sweep_main; sweep_main()",
        "sim=native", "sim.workers=1", "grid.t_limits=[0,0,0]", f"grid.r_limits=[0,0,{np.pi}]",
        f"grid.r_step={np.pi / 2}", "store=box.zarr", "progress=false",
    ]  # fmt: skip
    out = run(sweep, cwd=elsewhere, env=env).stdout
    # The box grasped as designed and turned by a half turn holds; turned by a quarter, the pads
    # land on its 158 mm face, wider than the stroke.
    assert "cells 4 (computed now 4): success 2, unstable 0, failure 2" in out, out
    score = [
        sys.executable, "-c", "import sys; from taskpose_mjx.cli import score_main; score_main(sys.argv[1:])",
        "box.zarr", "--example",
    ]  # fmt: skip
    p = float(run(score, cwd=elsewhere, env=env).stdout.split("=")[1])
    assert 0.0 <= p <= 1.0
    assert sorted(p.name for p in elsewhere.iterdir()) == ["box.zarr"]

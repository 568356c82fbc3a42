"""The package list: every package under taskpose_mjx/, plus conf/ and assets/ as package data.

pyproject.toml's `package-dir` maps `taskpose_mjx.conf` and `taskpose_mjx.assets` onto the top-level
folders; setuptools' automatic discovery cannot find packages that live outside their parent's folder.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["taskpose_mjx*"]), "taskpose_mjx.conf", "taskpose_mjx.assets"]
)

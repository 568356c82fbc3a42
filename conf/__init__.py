"""Hydra config groups of the command-line apps, shipped in the package as `taskpose_mjx.conf`."""

"""Package data: grippers, the mobile manipulator, example distributions and their provenance notes.

Shipped in the package as `taskpose_mjx.assets`; found with `importlib.resources`, never downloaded.
"""

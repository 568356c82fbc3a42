"""MuJoCo scenes of the tasks."""

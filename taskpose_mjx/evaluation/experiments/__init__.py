"""The decision experiments, one module per task."""

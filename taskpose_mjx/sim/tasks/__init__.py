"""Tasks whose acceptable error space the sweep simulates."""

"""The offline half: objects, scenes, tasks, the batch boundary, the sweep runner and rendering."""

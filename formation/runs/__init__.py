"""A run's files: atomic checkpoints, its directory (one owner at a time), signals, where its numbers came from."""

"""Seeded episodes, their metrics, the classical baseline, pictures, learning curves and ``report.html``."""

"""The typed configuration: the schema every group is checked against (its defaults are what ``python train.py``
runs), the paper's values over them, and the switches removed from it."""

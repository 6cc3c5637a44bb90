"""The typed configuration: the schema every group is checked against, and the switches removed from it."""

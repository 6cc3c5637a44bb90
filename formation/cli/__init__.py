"""What the entry points share: the configs registered with Hydra and typed, every check of a config, resumes."""

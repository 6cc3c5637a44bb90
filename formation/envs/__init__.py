"""The task behind TorchRL's ``EnvBase``: the native env (``make_env``) and the same task under VMAS physics."""

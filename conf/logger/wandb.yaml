# Weights & Biases under <run dir>/logs, offline unless wandb_mode=online (TorchRL's WandbLogger). Schema: formation.config.schema.LoggerConfig.
backend: wandb                    # csv | wandb | tensorboard | none
project: formation             # wandb project
wandb_mode: offline            # wandb never needs the internet unless set to online
log_every_frames: 10000        # scalars are written at most this often (and at every evaluation)

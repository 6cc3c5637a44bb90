# No logger: nothing under <run dir>/logs (the progress bar and the checkpoints stay). Schema: formation.config.schema.LoggerConfig.
backend: none                    # csv | wandb | tensorboard | none
project: formation             # wandb project
wandb_mode: offline            # wandb never needs the internet unless set to online
log_every_frames: 10000        # scalars are written at most this often (and at every evaluation)

# Actor and critic MLPs (paper Fig. 1: fully connected, ReLU hidden layers, tanh output). Schema: ModelConfig.
actor_cells: [128, 128]        # hidden layers of the shared actor (2x128: ~2x the updates/s of 2x256 here)
critic_cells: [128, 128]       # hidden layers of each of the twin critics

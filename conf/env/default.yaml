# The formation task (formation/envs/native.py) as train.py runs it by default: the recipe that learns any built-in
# team (docs/training.md), the schema's defaults (formation.config.schema.EnvConfig), every key commented here.
# env=paper: the paper's task (section 4.1), nine keys set otherwise.
backend: native           # native: p <- p + clip(a) dt (this file) | vmas: the same task under VMAS physics (env=vmas)
vmas:                     # backend = vmas only
  dynamics: kinematic     # kinematic: the force that makes the velocity the command | pid: VMAS's VelocityController (env=vmas_pid)
  collisions: true        # contact forces: agents are discs of diameter env.d_safe; obstacles colliding landmarks
  substeps: 1             # physics substeps per step (kinematic needs 1)
  pid_gains: [2.0, 6.0, 0.002]   # pid: gain, integral time, derivative time (VMAS's standard form)
  drag: 0.25              # pid: velocity damping per step
  max_force: 20.0         # pid: force bound
scenario: formation       # with env=vmas, a scenario of VMAS's own instead (e.g. navigation), with formation.n_agents agents
scenario_kwargs: {}       # ... and these arguments to it (command line: +env.scenario_kwargs.shared_rew=false); the formation keys below do not apply to it
num_envs: 48              # batched sub-environments E stepped together: the env step costs about the same at 24 and 48 (docs/notes/training-speed.md)
max_steps: null           # time limit; reaching it sets `truncated` (never `terminated`); null: from the team, the farthest trip at v_max + 50, at least 150
dt: 0.1                   # integration step: p <- p + clip(a, -v_max, v_max) * dt
v_max: 2.0                # action bound: a_High = -a_Low = v_max (paper Table 1: 2)
goal_distance_min: 4.0    # goal drawn at a uniform distance in [min, max] from the start centroid ...
goal_distance_max: 8.0    # ... in a uniform random direction, anew every episode
d_wp: 0.5                 # d_wap (paper): tolerance on goal distances and formation edges: success, eq. 5's rings, the team bonus
d_safe: 1.0               # d_safe (paper): collision distance: eq. 7's contact, the start grid's spacing, VMAS's disc diameter
observation: slot         # slot: [goal, own slot, k nearest others] - p_i, nothing depends on N (any team) | paper: absolute positions [p_i, p_g, p_j...] + one-hot (section 4.1.1)
observed_neighbours: 4    # beyond the paper: the k nearest other agents, nearest first (fewer: marked absent; 0: none)
observed_velocities: false  # slot observation only: each observed neighbour's velocity of the last step too (2k more entries, after the flags)
slot_assignment: swap     # beyond the paper: fixed (agent i flies slot i, the paper's A_FM / A_GFM rows) | greedy (slots from the starts, nearest pairs first) | swap (greedy, then pair swaps that uncross paths)
train_slot_assignment: null  # the training episodes' slot assignment where it is another (null: slot_assignment's)
goal_clip: 4.0            # slot observation only: the observed goal shortened to at most this norm, direction kept (0: no limit): a slot 16 from the goal looks like a trained one
neighbour_radius: 1.8     # slot observation only: others farther than this are observed as absent (0: no limit): on its slot (slots >= 2 apart) an agent sees no one
agent_frame: slot         # world | slot: each agent observes and acts in its own axes, x from the goal to its slot (slot observation, world slots)
obs_noise: 0.0            # std of Gaussian noise added to every observed position
noncooperative: []        # agent indices flown by the paper's script (straight to the goal, constant speed)
noncoop_speed: 1.0        # speed of non-cooperative agents
failed_agents: []         # agent indices that stop for good at `fail_step`
fail_step: -1             # step of the failure; -1 = never
reassign_on_failure: true  # beyond the paper: when an agent stops, slots are assigned again, the ones beside it left empty (needs slot_assignment greedy or swap)
noncooperative_prob: 0.0  # training with random roles: per episode, one random agent is non-cooperative with this probability
failure_prob: 0.0         # ... and one other stops for good at a random step in [0, max_steps / 2)
obstacles:
  count: 0                # circular obstacles per episode (the paper draws them but gives no sensor)
  radius_min: 0.3
  radius_max: 0.8
  observed: 0             # k nearest obstacles appended to each observation as (dx, dy, radius); zeros where there is none
  penalty: 0.0            # reward per step per touched obstacle (0 = not penalised; e.g. -50)
  near_penalty: 0.0       # per step per obstacle, times the near-miss ramp: 0 at near_margin of clearance, 1 at contact
  near_margin: 0.5        # the clearance at which the ramp begins
compile: false            # torch.compile the per-step maths (~1.6x on it at E = 1024; ~20 s to compile)

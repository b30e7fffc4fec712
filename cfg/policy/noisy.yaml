# Noisy perceptive policy (baseline): the vision network trained on heightmaps corrupted with the
# evaluation noises (envs/perception), in a curriculum that grows with the terrain level.
# A partial experiment: any of the sections run, robot, env, train, policy may be overridden here.
policy:
  type: noisy
  # Paper appendix "Implementation Details": hidden layers of each network (ELU).
  actor_hidden_dims: [512, 256, 128]
  critic_hidden_dims: [512, 256, 128]
  # Every layer of the heightmap encoder; the last width (64) is the terrain latent fed to the actor.
  terrain_encoder_dims: [128, 128, 64]
  velocity_estimator_dims: [512, 256, 32]   # then a linear layer to the 3 velocity components
  return_estimator_dims: [512, 256, 128]    # then a linear layer to the scalar return
  activation: elu
  # Initial std of the Gaussian action distribution (rsl-rl's default).
  init_noise_std: 1.0
  # Empirical observation normalisation inside each network (kept in checkpoints and exports).
  # Off: the env already scales its observations (legged_gym style), as Extreme Parkour does.
  obs_normalization: false
env:
  perception:
    # training noise plus the evaluation noises (gaussian, forward/lateral shifting, floating, zero map),
    # one drawn per episode, its level growing with the robot's terrain level (envs/perception/config.py)
    mode: noisy_curriculum

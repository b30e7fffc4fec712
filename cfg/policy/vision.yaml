# Vision policy: the actor sees proprioception, the velocity estimate and the encoded heightmap.
# A partial experiment: any of the sections run, robot, env, train, policy may be overridden here.
policy:
  type: vision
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
    mode: train   # the paper's training noise: 10 % Gaussian and a random delay of up to 0.5 s

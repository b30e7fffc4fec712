# Blind policy: the actor sees proprioception and the velocity estimate only; the heightmap is ignored
# (the terrain encoder is not built). Same rewards, action space and estimators as the vision policy.
# A partial experiment: any of the sections run, robot, env, train, policy may be overridden here.
policy:
  type: blind
  # Paper appendix "Implementation Details": hidden layers of each network (ELU).
  actor_hidden_dims: [512, 256, 128]
  critic_hidden_dims: [512, 256, 128]
  # Unused by the blind policy (no terrain encoder); kept so every policy file lists the same keys.
  terrain_encoder_dims: [128, 128, 64]
  velocity_estimator_dims: [512, 256, 32]   # then a linear layer to the 3 velocity components
  return_estimator_dims: [512, 256, 128]    # then a linear layer to the scalar return
  activation: elu
  # Initial std of the Gaussian action distribution. Not rsl-rl's 1.0: with 19-20 joints the action_rate
  # penalty (-0.3/s, the paper's) of std-1.0 noise outweighs every tracking reward, so with the summed
  # reward clipped at 0 (only_positive_rewards) every step's reward was 0 and PPO had no signal (0 % of
  # steps positive at std 1.0, 26 % at 0.5, 93 % at 0.3; g1, flat, zero-mean actions). 0.3 (x action_scale
  # 0.25 = 0.075 rad) is the largest that leaves almost every step positive.
  init_noise_std: 0.3
  # Empirical observation normalisation inside each network (kept in checkpoints and exports).
  # Off: the env already scales its observations (legged_gym style), as Extreme Parkour does.
  obs_normalization: false
env:
  # no actor heightmap is computed at all (saves the scan); the critic keeps its privileged map
  heightmap_enabled: false
  observations:
    actor_groups: [proprio]

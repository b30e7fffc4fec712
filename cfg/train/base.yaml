# Runner, PPO and estimator settings shared by every policy (vbcom.config.TrainCfg). Policy files
# (cfg/policy/*.yaml) and `--set train.<key>=value` override them.

# Rollout length per iteration. 24 steps is legged_gym's and the paper family's choice; a return
# window of T > 23 steps then always leaves the rollout (see estimators.beyond_rollout).
num_steps_per_env: 24
# Iterations of a full run (an Extreme-Parkour-sized budget); train.py --max-iterations overrides it.
max_iterations: 3000
# A checkpoint every save_interval iterations (plus the last one): a crash loses at most this many.
save_interval: 50
# float32 | bf16. bf16 runs the update's forward passes (actor, critic, both estimators) under
# torch.autocast bfloat16, output layers kept in float32; rollouts stay float32. Measured on 2 shared
# cores (bench/train_throughput.py, g1 vision, 1024 envs x 24 steps): update 11.6 s -> 4.9 s, and a
# 30-iteration learning check (bench/learning_check.py) showed no difference beyond seed noise. float32
# stays the default until full-length runs have been compared.
precision: float32
# torch intra-op threads of the PPO update (estimators + PPO); 0: every core this process may use,
# shared among torchrun's processes on one machine. The env sets torch to env.torch_threads (1) so that
# torch does not fight MuJoCo's physics threads during collection; the runner raises it for the update
# and restores it after (torch.set_num_threads costs ~10 ms per change, twice an iteration).
update_threads: 0
# Raise on NaN observations/rewards from the env instead of training on them.
check_for_nan: true
# TensorBoard event files in the run folder.
logger: tensorboard

algorithm:  # rsl-rl PPO (values of legged_gym / Extreme Parkour)
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95                 # GAE lambda
  value_loss_coef: 1.0
  entropy_coef: 0.01
  learning_rate: 1.0e-3     # initial; the adaptive schedule moves it to keep the KL near desired_kl
  max_grad_norm: 1.0
  optimizer: adam
  use_clipped_value_loss: true
  schedule: adaptive        # adaptive | fixed
  desired_kl: 0.01
  normalize_advantage_per_mini_batch: false   # rsl-rl default: normalise over the whole rollout

estimators:
  # td_lambda: the paper's target, the normalised lambda-weighted GAE returns over [t, t+T];
  # mc: the ablation, the discounted reward sum over [t, t+T] (vbcom/return_targets.py)
  return_target: td_lambda
  switch_period: 50         # T; the paper's best of {1, 5, 50, 100}
  lam: 0.95                 # lambda of the return window (the paper gives none; GAE's value)
  # The window past the rollout end: truncate (renormalise over the steps inside the rollout) or
  # last_value (fill the missing steps with the critic's value after the rollout).
  beyond_rollout: truncate
  velocity_learning_rate: 1.0e-3   # own Adam optimiser; PPO's initial rate
  return_learning_rate: 1.0e-3     # own Adam optimiser; PPO's initial rate
  max_grad_norm: 1.0               # gradient clipping of each estimator, as PPO's
  # Passes over the rollout per update (in PPO's num_mini_batches). PPO's 5: the paper trains the
  # estimators alongside the policy. They cost ~45 % of the update at 5; fewer trade accuracy for time.
  num_learning_epochs: 5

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
# torch.autocast bfloat16 (AMX/AVX512-BF16 on CPU), output layers kept in float32; rollouts stay float32.
# Learning check, same seed and settings (bench/learning_check.py --threads 1 --iterations 100
# --set train.estimators.num_learning_epochs=2; g1 blind, flat, 256 envs): mean episode return
# 1.68 -> 2.53 (float32) vs 1.69 -> 2.52 (bf16), episode length 61.2 -> 73.0 vs 61.2 -> 71.2, velocity
# estimator loss 0.020 -> 0.0046 vs 0.020 -> 0.0045: no difference beyond seed noise. The update is
# 2.5x faster (bench/train_throughput.py, g1 vision, 1024 envs x 24 steps, 1 update thread, 2 shared
# cores: 9.4 s float32 vs 3.8 s bf16), so bf16 is the default; float32 stays available.
precision: bf16
# torch intra-op threads of the PPO update (estimators + PPO); 0: every core this process may use,
# shared among torchrun's processes on one machine. The env sets torch to env.torch_threads (1) so that
# torch does not fight MuJoCo's physics threads during collection; the runner raises it for the update
# and restores it after (twice an iteration; a change cost well under 1 ms here). Only count cores that
# are free: on 2 cores shared with another busy process, 2 update threads took 35-38 s per update
# against 3.8-9.4 s on 1 thread (the threads wait at every op for the descheduled one), so on a shared
# machine set it to 1.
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
  velocity_learning_rate: 1.0e-3   # own Adam optimiser; PPO's initial rate (>= 0; 0 freezes the estimator)
  return_learning_rate: 1.0e-3     # own Adam optimiser; PPO's initial rate (>= 0; 0 freezes the estimator)
  max_grad_norm: 1.0               # gradient clipping of each estimator, as PPO's
  # Passes over the rollout per update (in PPO's num_mini_batches). 2, not PPO's 5: each pass is a
  # forward and backward pass of two 690-wide MLPs over the whole rollout, ~45 % of the update at 5. In the
  # 100-iteration learning check above the velocity-estimator loss reached the same 0.0045 by iteration
  # 100 with 2 passes as with 5 passes by iteration 50 (0.004), the return-estimator loss 0.018 vs 0.010;
  # the estimators then cost 0.9 s instead of ~2.0 s of a bf16 update (1 thread).
  num_learning_epochs: 2

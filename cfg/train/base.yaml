# Runner, PPO and estimator settings shared by every policy (vbcom.config.TrainCfg). Policy files
# (cfg/policy/*.yaml) and `--set train.<key>=value` override them.

# Rollout length per iteration. 24 steps is legged_gym's and the paper family's choice; a return
# window of T > 23 steps then always leaves the rollout: estimators.beyond_rollout carries it over.
num_steps_per_env: 24
# Iterations of a full run (an Extreme-Parkour-sized budget); train.py --max-iterations overrides it.
max_iterations: 3000
# A checkpoint every save_interval iterations (plus the last one): a crash loses at most this many.
save_interval: 50
# auto | float32 | bf16. bf16 runs the update's forward passes (actor, critic, both estimators) under
# torch.autocast bfloat16, output layers kept in float32; rollouts stay float32. auto (vbcom/precision.py)
# picks bf16 where the hardware computes it natively (CPU flag amx_bf16 or avx512_bf16; CUDA:
# torch.cuda.is_bf16_supported()) and float32 elsewhere, where emulated bf16 made the update 3.9x slower
# (issue 10: 27.85 s vs 7.18 s on a 2-core AVX-512 Xeon without AMX); train.py prints which and why.
# Learning check, same seed and settings (bench/learning_check.py --threads 1 --iterations 100
# --set train.estimators.num_learning_epochs=2; g1 blind, flat, 256 envs): mean episode return
# 1.68 -> 2.53 (float32) vs 1.69 -> 2.52 (bf16), episode length 61.2 -> 73.0 vs 61.2 -> 71.2, velocity
# estimator loss 0.020 -> 0.0046 vs 0.020 -> 0.0045: no difference beyond seed noise. With AMX the update
# is 2.5x faster (bench/train_throughput.py, g1 vision, 1024 envs x 24 steps, 1 update thread, 2 shared
# cores: 9.4 s float32 vs 3.8 s bf16).
precision: auto
# torch intra-op threads of the PPO update (estimators + PPO): auto | 0 | a count. The env sets torch to
# env.torch_threads (1) so that torch does not fight MuJoCo's physics threads during collection; the
# runner raises it for the update and restores it after (a change cost well under 1 ms here). No fixed
# count fits every machine: on 2 cores shared with another busy process 2 update threads took 35-38 s per
# update against 3.8-9.4 s on 1 thread (OpenMP's threads wait at every op for the descheduled one), while
# on an idle 2-core machine 2 threads were 1.5x faster (2.41 s vs 3.61 s; bench/train_throughput.py,
# g1 vision, 1024 envs, bf16 on AMX). Most of the collapse is OpenMP's spinning wait: with
# OMP_WAIT_POLICY=PASSIVE, which train.py sets before torch loads unless the environment sets it, 2 busy
# threads cost 1.07-1.09x one (one inter-op thread did not help; README, "Threads"). auto (vbcom/update_threads.py): after a warm-up update,
# one update on 1 thread and one on every core this process may use (os.sched_getaffinity, shared among
# torchrun's processes), keep every core only if it beats 1 thread by more than update_threads_margin
# (else 1 thread), and probe again every
# update_threads_probe_every updates, so a machine that becomes busy or idle is followed; a probe on the
# slower count costs one slower update. The choice and the probe times go to TensorBoard
# (Perf/update_threads, Perf/update_time_<n>_threads) and a console line when it changes. 0: every core
# of the process; n: exactly n threads.
update_threads: auto
update_threads_probe_every: 50
# 1 thread's time must exceed (1 + margin) x every core's for auto to choose every core. 0.25: an idle
# 2-core Zen 3 EPYC measured 1.8x (g1 blind / vision, 512 envs, float32: 9.84 / 5.56 s and 11.42 / 6.31 s),
# two trainings sharing it as little as 1.05x (12.12 / 11.50 s) at a probe, and gave 1,236 samples/s on
# 2 threads each against 1,399 on 1 (bench/side_by_side.py, README "Threads"); the old margin was 0.05.
update_threads_margin: 0.25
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
  # The window past the rollout end. carry: keep the last T + L steps across iterations, so that every
  # target spans its whole window [t, t+T] (vbcom/return_window.py; the estimator learns from the steps
  # that ended T steps ago and skips the first ceil(T / L) iterations). Cut at the rollout instead, T = 23,
  # 50 and 100 gave identical targets with 24-step rollouts (issue 9). The cut ablations: truncate
  # (renormalise over the steps inside the rollout) or last_value (fill the missing steps with V(s_L)).
  beyond_rollout: carry
  velocity_learning_rate: 1.0e-3   # own Adam optimiser; PPO's initial rate (>= 0; 0 freezes the estimator)
  return_learning_rate: 1.0e-3     # own Adam optimiser; PPO's initial rate (>= 0; 0 freezes the estimator)
  max_grad_norm: 1.0               # gradient clipping of each estimator, as PPO's
  # Passes over the rollout per update (in PPO's num_mini_batches). 2, not PPO's 5: each pass is a
  # forward and backward pass of two 690-wide MLPs over the whole rollout, ~45 % of the update at 5. In the
  # 100-iteration learning check above the velocity-estimator loss reached the same 0.0045 by iteration
  # 100 with 2 passes as with 5 passes by iteration 50 (0.004), the return-estimator loss 0.018 vs 0.010;
  # the estimators then cost 0.9 s instead of ~2.0 s of a bf16 update (1 thread).
  num_learning_epochs: 2
  # train.py --estimators-only: where each variant's estimator starts. fresh: new weights and normaliser,
  # the Table II protocol (each variant learns its own target from scratch). source: a copy of the frozen
  # policy's own estimator and its normaliser (fresh optimiser), to fine-tune it, e.g. on handover rollouts
  # (train.handover.partner), where fresh estimators had not caught up in 4.9 M samples (training log,
  # thirty-second session).
  variant_init: fresh

symmetry:
  # Left-right mirror symmetry (rsl-rl's symmetry extension, vbcom/symmetry.py; the maps of every observation
  # group and of the actions come from the robot's MJCF and the env's layout, envs/observation_mirror.py,
  # and are checked at start-up). Off by default: see the measurements below.
  # First side-by-side check (bench/learning_check.py --robot g1 --policy blind --num-envs 128 --threads 1
  # --precision bf16, with and without --set train.symmetry.use_data_augmentation=true, both runs at once on
  # the 2 shared cores under heavy load from other jobs, one seed, read from the per-iteration printout as
  # both were stopped after 20 min): at equal iterations 126-135, mean reward 2.71 with augmentation vs 2.40
  # without, episode length 75 vs 76 steps, velocity-estimator loss 0.005 vs 0.006, goals reached 0 % in
  # both (before issue 9's section-1 fixes); an iteration took 1.37x as long (8.7 s vs 6.4 s), so at equal
  # wall-clock (1183 s) augmentation was at iteration 135 (reward 2.71), no augmentation at 185 (2.48).
  # Second check, after issue 9's fixes (bench/learning_curve.py --robot g1 --policy blind --terrain flat
  # --num-envs 256 --threads 1 --update-threads 1 --precision bf16 --seed 1, with and without augmentation,
  # both at once on the 2-core AMX Xeon, 9.2 min each): at equal samples the episode length was the same
  # (1.19 vs 1.21 s at iterations 20-30, 1.31 vs 1.29 s at 50-60, with vs without), but an iteration took
  # 1.5x as long with augmentation (83 vs 126 iterations in 9.2 min), so at equal wall-clock the plain run
  # was ahead (1.54 vs 1.48 s over the last 10 iterations). On a 2-core CPU augmentation buys nothing per
  # sample early on and costs wall-clock: the default stays off. Worth re-measuring once policies walk
  # (symmetry mostly pays for gait quality) and on a GPU, where the doubled update is cheap.
  # use_data_augmentation: every PPO minibatch also holds its mirror image (doubles the PPO update's work).
  use_data_augmentation: false
  # use_mirror_loss: add mirror_loss_coeff * MSE(pi(mirror(o)), mirror(pi(o))) on the action means;
  # needs a positive coefficient (and a positive coefficient needs use_mirror_loss: true).
  use_mirror_loss: false
  mirror_loss_coeff: 0.0
  # With data augmentation, the velocity and return estimators also train on the mirrored histories
  # (targets: mirrored velocity, the same return): the estimate fed to the policy then mirrors with the
  # state, as the policy's mirrored samples assume. Doubles the estimators' share of the update.
  augment_estimators: true

handover:
  # Handover training (not in the paper; vbcom/handover.py). At play time VB-Com hands a robot from one
  # policy to the other mid-stride, most often at a gap, hurdle or obstacle (docs/results: 80 % of the
  # switches within 0.5 m of one at TL 1), and a fall within 1 s is 1.5-1.7x as likely after a switch as
  # after any step: each policy was trained only on its own states. With a partner checkpoint (the other
  # policy of the pair, same robot), the partner drives random stretches of the learner's episodes
  # (deterministic actions; stretches geometric with mean mean_partner_steps, partner_share of the steps
  # on average, the owner drawn anew at every episode start). Those steps give the learner no policy
  # gradient (advantage 0, the others normalised among themselves) and the return estimator skips every
  # step whose window [t, t + T] holds one; the critic and the velocity estimator learn from all steps.
  # The episode statistics and the terrain curriculum count the partner's steps too. A blind run with a
  # perceptive partner needs env.heightmap_enabled=true (the blind actor ignores the map).
  partner: null             # e.g. checkpoints/g1/blind.pt when training the vision policy
  partner_share: 0.3
  mean_partner_steps: 50    # T, the estimators' switch period

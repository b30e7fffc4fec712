# ParkourEnv configuration (envs.config.EnvCfg), loaded strictly: an unknown key is an error.
# Sections left out take their dataclass defaults, each commented in its source file:
#   sim, domain_rand  -> envs/sim_config.py      terrain    -> envs/terrain/config.py (train.py merges
#   perception        -> envs/perception/config.py             cfg/terrain/<name>.yaml into `terrain`)
#   rewards (params)  -> envs/rewards/params.py  reward WEIGHTS live with the robot (cfg/robot/<name>.yaml)

episode_length_s: 20.0      # s, the SHORTEST episode (Extreme Parkour's length); each robot's episode is stretched
                            # to its command so that every goal is reachable (commands.episode_time_slack)
heightmap_enabled: true     # compute the actor's perceived heightmap; the blind policy sets false (and drops
                            # "heightmap" from observations.actor_groups)
curriculum: true            # legged_gym rows curriculum from the fraction of goals reached (off in evaluation)
joint_vel_limit: 20.0       # rad/s, dof_vel_limits reward (MuJoCo models carry no speed limits; below Unitree's 20-37 rad/s)
clip_actions: 10.0          # actions clipped to +-10 before PD targets (0.25 * 10 = 2.5 rad: never binding in practice)
torch_threads: 1            # torch intra-op threads set at env construction (0 = leave as is): more threads fight
                            # MuJoCo's physics threads for the cores (env step 2-4x slower, bench/env_throughput.py)

heightmap:                  # robot-centric, yaw-aligned sample grids (envs/sensors/config.py)
  actor:                    # the paper's actor map: forward -0.35..0.85 m, lateral -0.35..0.35 m
    forward_range: [-0.35, 0.85]
    lateral_range: [-0.35, 0.35]
    spacing: 0.05           # m: two points across a 0.1 m hurdle (25 x 15 = 375 values)
  critic:                   # the paper's larger critic map, 1.6 m x 1.0 m (33 x 21 = 693 values)
    forward_range: [-0.4, 1.2]
    lateral_range: [-0.5, 0.5]
    spacing: 0.05

commands:
  # m/s, v_c drawn uniformly at reset. The paper's table says [0, 1]; a command near 0 never finishes a
  # 16 m course (v_c = 0.1 would need a 200 s episode), so the low end is 0.5: the training range
  # [0.5, 1.0] is centred on 0.75 m/s, the evaluation command (cfg/eval/*.yaml), just above the paper's
  # reported average velocity of VB-Com, 0.71 m/s, which includes the slow-downs at obstacles.
  lin_vel_range: [0.5, 1.0]
  yaw_rate_range: [-0.5, 0.5]  # rad/s, the paper's table (only for policies that use a yaw-rate command)
  goal_radius: 0.2          # m, a goal is reached within this distance (Extreme Parkour) ...
  goal_hold_s: 0.1          # s ... held this long (5 policy steps)
  resampling_time_s: 0.0    # 0: one v_c per episode
  # Each episode lasts max(episode_length_s, slack * course length / v_c + 8 x 0.1 s of goal holds): the
  # whole course is reachable at the commanded speed with 25 % to spare for turns and obstacles (16 m at
  # 0.5 m/s: 40.8 s; at 1 m/s: 20.8 s). Time-outs are bootstrapped, so the longer episodes do not change
  # the value scale. The curriculum compares goals reached with the goals this time allowed. 0: fixed length.
  episode_time_slack: 1.25
  # Speed-command curriculum (envs/command_curriculum.py, legged_gym's commands.curriculum): v_c is drawn
  # from start_range at first and the range moves step x the way to lin_vel_range each window_s of
  # simulated time in which the ended episodes tracked the goal velocity (episode mean of
  # min(<d, v>, v_c) / v_c) at >= threshold; it never moves back, and checkpoints carry its progress.
  # Off by default (the paper trains on one range); the shipped G1 policies train with it on from
  # iteration 2,500 (checkpoints/README.md): a standing policy earns 2-5x more goal-velocity reward for
  # the same shuffle at slow commands. The longest episode follows the slowest command of either range.
  curriculum:
    enabled: false
    start_range: [0.2, 0.5]   # m/s at progress 0
    threshold: 0.5            # tracking at which the range moves on (legged_gym widens at 0.8 of the maximum)
    step: 0.1                 # 10 moves from start_range to lin_vel_range
    window_s: 20.0            # s of simulated time per judgement (about one episode, as legged_gym)
    # flat: judge only the episodes on flat courses; all: every ended episode. On gaps and hurdles the
    # terrain, not the speed, holds a robot back until it can cross them (the terrain curriculum's job):
    # G1 vision at v_c <= 0.5 reached 45 % of the goals on flat courses and 2-5 % on gaps and hurdles, and
    # its tracking over all courses stayed at 0.24-0.38 for 700 iterations.
    judge_on: flat

observations:
  history_length: 10        # H frames of proprio_history, oldest first, newest last (SPEC default)
  clip: 100.0               # proprioceptive values clipped after scaling (legged_gym)
  clip_heights: 2.0         # m: heightmaps clipped to +-2 (a gap floor reads ~-2.3 below the base -> -2)
  actor_groups: [proprio, heightmap]  # num_obs = their widths; the VB-Com runner picks its own groups
  critic_groups: [critic]             # num_privileged_obs
  scales:                   # legged_gym scales
    command: 1.0
    dof_pos: 1.0
    dof_vel: 0.05
    ang_vel: 0.25
    gravity: 1.0
    last_action: 1.0
    lin_vel: 2.0            # critic only
    heights: 1.0
  noise:                    # uniform +-value in raw units, legged_gym defaults; commands/actions get none
    enabled: true
    noise_level: 1.0        # multiplier of every scale below, in [0, 5]
    dof_pos: 0.01           # rad, in [0, 0.5]
    dof_vel: 1.5            # rad/s, in [0, 10]
    ang_vel: 0.2            # rad/s, in [0, 2]
    gravity: 0.05           # in [0, 0.5] (unit-vector components)

termination:
  min_base_height: 0.3      # m above the course floor level, not the terrain under the pelvis (a 0.4 m hurdle would make a crouch a fall); standing: G1 0.73, H1 ~1.0
  max_roll: 1.0             # rad (~57 deg)
  max_pitch: 1.0            # rad
  gap_fall_depth: 0.3       # m below the floor: the robot dropped into a pit (pits are 1.5-1.8 m deep)

init_state:                 # small noise around the default pose: no large joint offsets on a humanoid
  pos_noise_xy: 0.1         # m around the tile's spawn point
  yaw_noise: 0.2            # rad around the heading to the first goal
  joint_pos_noise: 0.03     # rad
  joint_vel_noise: 0.0      # rad/s
  base_vel_noise: 0.0       # m/s, rad/s
  height_offset: 0.02       # m above RobotCfg.init_height, dropped gently onto the floor

late_obstacle:              # env.drop_obstacle(ids, distance_ahead, size): the paper's dynamic obstacles
  perception_lag_s: 1.0     # s before the perceived map shows it (elevation-map integration); 1e6 = never
  default_distance_ahead: 1.0  # m in front of the base when drop_obstacle gets no distance

rewards:                    # the other reward parameters keep their defaults (envs/rewards/params.py)
  regularisation_curriculum:  # envs/rewards/regularisation_curriculum.py: the clip floored 100 % of the shipped
    enabled: false            # runs' steps, so no penalty had a gradient; this weights them by a growing scale
    initial_scale: 0.05       # x the regularisation sum (G1 vision 6,475: -15 /s at full weights, floor ~-0.5 /s)
    target_below_floor_share: 0.25  # grows while at most a quarter of the steps lie below the clip's floor
    growth: 1.1               # x per move: 0.05 -> 1 in 32 moves
    window_s: 5.0             # s of simulated time per judgement (~10 iterations of 24 steps)
    pin_scale: null           # a value in (0, 1] holds the scale there, over a resumed run's too: put a vision and
                              # a blind run on one reward scale before composing them (VB-Com compares returns)

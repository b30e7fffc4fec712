# The paper's evaluation protocol (EvalCfg, vbcom/evaluation/protocol.py): 10 episodes x 3 terrains x 3
# repeats at the maximum terrain level, per method and noise level (0, 30, 70, 100 %).
methods: [vbcom, vision, blind, noisy]   # valid: vbcom, vision, blind, noisy (needs --noisy CKPT), alternating
noises: [gaussian, forward, lateral, floating, zero]  # valid: the envs.perception noise registry
levels: [0.0, 0.3, 0.7, 1.0]             # noise levels in [0, 1]
terrains: [gap, hurdle, obstacle]        # valid: gap, hurdle, obstacle, flat
repeats: 3                               # mean +- std over these
episodes: 10                             # one batch per setting: num_envs = episodes
terrain_level: 1.0                       # maximum curriculum level (TL = 1)
max_episode_s: null                      # s, a fixed length; null = as in training (>= 20 s, stretched to the command)
command_lin_vel: 0.75                    # m/s, every episode's v_c: just above the paper's 0.71 m/s average velocity
                                         # (evaluation runs without pushes; DR, spawn noise stay: vbcom/evaluation/runner.py)
batch: terrains_repeats                  # terrains x repeats of a (method, noise, level) in one batch (seed*1000);
                                         # setting: one batch per setting, repeat r with seed*1000 + r
seed: 0                                  # shared by all methods: the same courses and spawns
ablation: none                           # none | alpha | period
alphas: [2.0, 0.5, 0.1, null]            # alpha ablation (Table III); null = without G_th
late_obstacle_step: null                 # e.g. 100: drop an obstacle ahead of every robot after 2 s
late_obstacle_distance: 1.0              # m ahead of the base along its heading
late_obstacle_size: [0.3, 0.6, 1.6]      # m, full size (x, y, z): a wall to walk around
trace_steps: 150                         # 3 s of G_v / G_b / phase for the returns figure

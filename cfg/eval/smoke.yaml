# A tiny protocol for the demo and tests: seconds, not hours. Numbers from it are not the paper's.
methods: [vbcom, vision, blind]
noises: [forward]
levels: [0.0, 1.0]
terrains: [hurdle]
repeats: 2
episodes: 2
terrain_level: 1.0
max_episode_s: 2.0                       # s, a fixed length; null = as in training (>= 20 s, stretched to the command)
command_lin_vel: 0.75                    # m/s, every episode's v_c: just above the paper's 0.71 m/s average velocity
                                         # (evaluation runs without pushes; DR, spawn noise stay: vbcom/evaluation/runner.py)
seed: 0
ablation: none
alphas: [2.0, 0.5, 0.1, null]
late_obstacle_step: null
late_obstacle_distance: 1.0
late_obstacle_size: [0.3, 0.6, 1.6]
trace_steps: 100

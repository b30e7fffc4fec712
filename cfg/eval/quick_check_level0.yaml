# The quick check that chooses which checkpoints to ship (docs/training_log.md, the model cards' history):
# the paper's protocol (cfg/eval/paper.yaml) cut to VB-Com and Vision at forward noise 0 and 100 %, about
# 3 min per level on one core of the Zen 3 EPYC instead of 40. quick_check.yaml: the same at TL = 1.
#   python play.py --cfg cfg/eval/quick_check_level0.yaml --vision RUN/model_N.pt --blind RUN/model_M.pt \
#       --max-joint-speed 15.35 --threads 1 --out /tmp/qc   [--seed 1: the second course set]
# --max-joint-speed fixes VB-Com's guard: a vision file from runs/ has no calibrated one (then 10 rad/s),
# so candidates are compared on one guard. Choose on both levels and both course sets; the full tables
# (cfg/eval/paper*.yaml) then confirm a shipped set, since the quick check chose it.
methods: [vbcom, vision]                 # valid: vbcom, vision, blind, noisy (noisy needs --noisy CKPT)
noises: [forward]                        # the noise that hides what lies ahead: Vision's worst case
levels: [0.0, 1.0]                       # noise levels in [0, 1]
terrains: [gap, hurdle, obstacle]        # valid: gap, hurdle, obstacle, flat
repeats: 3                               # mean +- std over these
episodes: 10                             # one batch per setting: num_envs = episodes
terrain_level: 0.0                       # TL = 0, as cfg/eval/paper_level0.yaml
max_episode_s: null                      # s, a fixed length; null = as in training (>= 20 s, stretched to the command)
command_lin_vel: 0.75                    # m/s, every episode's v_c, as the paper's protocol
batch: terrains_repeats                  # terrains x repeats of a (method, noise, level) in one batch (seed*1000)
seed: 0                                  # shared by all methods: the same courses and spawns
ablation: none                           # none | alpha | period
alphas: [2.0, 0.5, 0.1, null]            # alpha ablation (Table III); null = without G_th
late_obstacle_step: null                 # e.g. 100: drop an obstacle ahead of every robot after 2 s
late_obstacle_distance: 1.0              # m ahead of the base along its heading
late_obstacle_size: [0.3, 0.6, 1.6]      # m, full size (x, y, z): a wall to walk around
trace_steps: 150                         # 3 s of G_v / G_b / phase for the returns figure

# The quick check that chooses which checkpoints to ship (docs/training_log.md, the model cards' history):
# the paper's protocol cut to VB-Com and Vision at 0 % noise and at 100 % forward and floating noise, about
# 5 min per level on one core of the Zen 3 EPYC instead of 40. quick_check_level0.yaml: the same at TL = 0.
#   python play.py --cfg cfg/eval/quick_check.yaml --vision RUN/model_N.pt --blind RUN/model_M.pt \
#       --max-joint-speed 15.35 --threads 1 --out /tmp/qc   [--seed 1: the second course set]
# bench/quick_check.py runs both levels on both course sets and prints the 12 figures and their mean.
# Its --hold / --period / --alpha check a VB-Com switching-rule variant on the same courses.
# --max-joint-speed fixes VB-Com's guard: a vision file from runs/ has no calibrated one (then 10 rad/s),
# so candidates are compared on one guard. Choose on both levels and both course sets; the full tables
# (cfg/eval/paper*.yaml) then confirm a shipped set, since the quick check chose it.
# Every key left out is EvalCfg's default (vbcom/evaluation/protocol.py), which is the paper's protocol as
# cfg/eval/paper.yaml writes it out: courses, episodes, repeats, command and seed.
methods: [vbcom, vision]                 # valid: vbcom, vision, blind, noisy (needs --noisy CKPT), alternating
# forward hides what lies ahead; floating (the map 1 m up or down) costs Vision the most goals in Table I
# (15.4 % at TL 1, 100 %). Each setting is its own batch on the same courses, so the forward rows are the
# same with or without floating (the quick checks up to 2026-12-21, tenth session, ran forward only).
noises: [forward, floating]
levels: [0.0, 1.0]                       # noise levels in [0, 1]

# Goals against terrain level (play.py --cfg cfg/eval/terrain_levels.yaml; vbcom/evaluation/level_sweep.py):
# the protocol once per terrain level, on the terrain row nearest each (10 rows: TL = row / 9), to show how
# far along the curriculum the policies have come where they do not master the paper's TL = 1 yet.
# Every key left out is EvalCfg's default (vbcom/evaluation/protocol.py). About 40 min on one core of the
# 2-core Zen 3 EPYC for the three methods at six levels.
methods: [vbcom, vision, blind]          # valid: vbcom, vision, blind, noisy (needs --noisy CKPT), alternating
noises: [forward]                        # what lies ahead hidden at 100 %
levels: [0.0, 1.0]                       # noise levels in [0, 1]
terrains: [gap, hurdle, obstacle]        # valid: gap, hurdle, obstacle, flat
terrain_levels: [0.0, 0.11, 0.22, 0.33, 0.56, 1.0]  # rows 0, 1, 2, 3, 5 and 9 of the training terrain

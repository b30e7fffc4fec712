# Parkour terrain (TerrainCfg, envs/terrain/config.py): rows = difficulty levels, columns = terrain types.
# Ranges: {low: [a, b], high: [c, d]} samples uniformly in [a + b*TL, c + d*TL]; TL = row / (num_rows - 1).
num_rows: 10                 # difficulty levels (legged_gym default); evaluation uses the last row (TL = 1)
num_cols: 10                 # courses per level: 3 gap, 3 hurdle, 3 obstacle, 1 flat
terrain_proportions:         # fraction of the columns per type (valid: flat, gap, hurdle, obstacle; sum 1)
  gap: 0.3
  hurdle: 0.3
  obstacle: 0.3
  flat: 0.1                  # a little flat ground keeps plain walking in the data
tile_length: 18.0            # m along the course (Extreme Parkour's tile size)
tile_width: 4.0              # m across; gaps span all of it, so they cannot be walked around
num_goals: 8                 # the paper: 8 goals per course, each after one feature
start_margin: 1.0            # m from the tile's start to the spawn point
end_margin: 1.0              # m after the last goal; goal spacing = (18 - 1 - 1) / 8 = 2 m
feature_position: [0.4, 0.6] # feature centre as a fraction of its goal segment (0.8-1.2 m after the previous goal)
goal_lateral_jitter: 0.0     # m; the paper's courses are straight
goal_clearance: 0.3          # m of plain floor guaranteed between a feature and the neighbouring goals
resolution: 0.05             # m per height-grid cell (= heightmap spacing)
border: 3.0                  # m of flat floor around the grid
floor_thickness: 2.0         # m; floor boxes span z in [-2, 0], deeper than any gap
friction: [1.0, 0.005, 0.0001]  # MuJoCo sliding, torsional, rolling friction of every terrain geom
gap:                         # paper: width [0.1+0.5TL, 0.2+0.6TL] (along course), depth 1.5-1.8
  width: {low: [0.1, 0.5], high: [0.2, 0.6]}
  depth: {low: [1.5, 0.0], high: [1.8, 0.0]}
  # A feature curriculum is a --set away, e.g. width low [0.02, 0.58], high [0.05, 0.75]: 2-5 cm cracks at
  # TL 0 (narrower than G1's 0.17 m sole, which wedges into a 0.1-0.2 m one), the paper's at TL 1.
  # Evaluation always uses the paper's features, gaps, hurdles and obstacles (vbcom/evaluation/runner.py).
hurdle:                      # paper: height [0.1+0.1TL, 0.2+0.2TL], thickness 0.1-0.2, width 0.8-1.0
  height: {low: [0.1, 0.1], high: [0.2, 0.2]}
  thickness: {low: [0.1, 0.0], high: [0.2, 0.0]}
  width: {low: [0.8, 0.0], high: [1.0, 0.0]}
obstacle:                    # paper: length [0.1+0.1TL, 0.2+0.2TL] (lateral), width 0.2-0.4 (along course), height 1.4-1.8
  length: {low: [0.1, 0.1], high: [0.2, 0.2]}
  thickness: {low: [0.2, 0.0], high: [0.4, 0.0]}
  height: {low: [1.4, 0.0], high: [1.8, 0.0]}
move_up_completion: 0.75     # reached >= 6 of 8 goals -> one level up
move_down_completion: 0.25   # reached < 2 of 8 goals -> one level down
# With 8 gaps in a row, 6 of 8 to move up and < 2 to move down hold a robot only on a row where it crosses
# ~86 % of the gaps: the G1 gap robots stayed on row 0 (0.1-0.2 m gaps). The G1 runs since 2026-12-21
# (thirteenth session) train with --set env.terrain.move_up_completion=0.5 --set
# env.terrain.move_down_completion=0.125 (legged_gym's half the course; ~72 %): docs/training_log.md.
max_init_level: 4            # robots start on rows 0..4
seed: 0                      # same seed -> identical terrain

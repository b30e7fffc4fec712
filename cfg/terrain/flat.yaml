# Flat courses only (TerrainCfg): warm-up and learning checks. Same course geometry as parkour.yaml,
# so goals, spawn points and the curriculum behave the same; there are simply no features.
num_rows: 4                  # levels still exist (the curriculum runs) but all tiles are flat
num_cols: 4
terrain_proportions:
  flat: 1.0
tile_length: 18.0            # m; goal spacing 2 m as in parkour.yaml
tile_width: 4.0
num_goals: 8
start_margin: 1.0
end_margin: 1.0
goal_lateral_jitter: 0.0     # m; straight courses
resolution: 0.05
border: 3.0
friction: [1.0, 0.005, 0.0001]
move_up_completion: 0.75
move_down_completion: 0.25
max_init_level: 3            # any row: they are all the same
seed: 0

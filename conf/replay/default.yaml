# Multi-table N-step replay, CPU default: 400k transitions split over the tables by share,
# observations in float16 (about 1 GB in all).
capacity_per_table: 200000    # used when capacity_total is null
capacity_total: 400000
obs_dtype: float16
min_fill: 5000
min_table_rows: 1
seed: ${seed}             # follows the run seed (sophy train seed=K)

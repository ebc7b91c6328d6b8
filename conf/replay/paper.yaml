# The paper's replay: 10^7 transitions over ~10 tables, training from 40,000 (docs/paper.md §5).
capacity_per_table: 1000000
capacity_total: 10000000
obs_dtype: float16
min_fill: 40000
min_table_rows: 1
seed: ${seed}             # follows the run seed (sophy train seed=K)

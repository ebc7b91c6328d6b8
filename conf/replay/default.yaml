# Multi-table N-step replay, CPU default.
capacity_per_table: 200000
obs_dtype: float32
min_fill: 2000
samples_per_insert: 4.0
tolerance: 10000.0
min_table_rows: 1
seed: 0

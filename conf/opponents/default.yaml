# The opponent population (docs/paper.md §6): the built-in AI with sampled skill, frozen snapshots
# of this run, and policies named by checkpoint path or MLflow model URI.
builtin_ai: {weight: 0.7, pace: [0.84, 0.92], skill_std: 0.015}  # about 1.18x-1.08x the reference lap
snapshots: {weight: 0.3, every_epochs: 5, keep: 5}
policies: []   # e.g. [{uri: runs/train/.../checkpoints/latest, weight: 0.2}]

# The opponent population (docs/paper.md §6): the built-in AI with sampled skill, frozen snapshots
# of this run, and policies named by checkpoint path or MLflow model URI.
builtin_ai: {weight: 0.7, pace: [0.85, 0.97], skill_std: 0.015}
snapshots: {weight: 0.3, every_epochs: 5, keep: 5}
policies: []   # e.g. [{uri: runs/train/.../checkpoints/latest, weight: 0.2}]

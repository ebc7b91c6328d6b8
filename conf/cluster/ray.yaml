# Join an existing Ray cluster (`ray start --head`, or RAY_ADDRESS); paths are absolute.
runner: ray
address: auto
num_cpus: null
rollout_workers: 4
colocate: false             # rollout actors beside the learner
worlds_per_worker: 4
cars_per_world: 20
cpus_per_worker: 1.0
cpus_learner: 2.0
max_restarts: 3
rollout_niceness: 10          # the rollout runs in what the learner leaves (orchestration/config.py)
job_cpus: 1.0                # one sweep job under hydra/launcher=sophy_ray (it runs in-process)

# The embedded default: a local Ray cluster started in this process with explicit CPUs.
runner: ray                 # ray | inprocess (same loop, no Ray; used by the tests)
address: null               # null: start a local cluster; auto: join `ray start --head`
num_cpus: 2
rollout_workers: 1          # with 2+, worker 0 mostly evaluates
colocate: auto              # the learner actor runs the workers in turns with its updates where its matmuls are fp32 (auto; docs/speed.md)
worlds_per_worker: 3
cars_per_world: 20
cpus_per_worker: 1.0
cpus_learner: 1.0
max_restarts: 3
rollout_niceness: 10          # the rollout runs in what the learner leaves (orchestration/config.py)
job_cpus: 1.0                # one sweep job under hydra/launcher=sophy_ray (it runs in-process)

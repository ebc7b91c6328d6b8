"""The in-process runner: the same loop as on Ray, with the workers and the trainer called in turn.

Each round, every worker collects ``chunk_steps`` steps of all its worlds, the trainer takes
the data and runs the updates it is owed (one per ``car_steps_per_update`` car-steps), and at
each epoch end the weights go to every worker. Used by the tests and by ``cluster.runner=inprocess``.
"""

from __future__ import annotations

from sophy.orchestration.run_session import RunResult, RunSession


def run_inprocess(session: RunSession) -> RunResult:
    spec = session.spec
    workers = [session.make_worker(i) for i in range(spec.cluster.rollout_workers)]
    weights = session.trainer.learner.policy_weights()
    for w in workers:
        w.set_weights(weights, session.trainer.learner.updates)
    stopped_by = None
    try:
        while (stopped_by := session.should_stop()) is None:
            for w in workers:
                chunk = w.collect(spec.trainer.chunk_steps, session.next_task)
                session.add_data(chunk.transitions, chunk.car_steps)
                session.handle_reports(chunk.reports)
                session.add_timers(chunk.timers)
            while True:
                out = session.train()
                if out["epoch_ended"]:
                    weights, _ = session.end_epoch()  # in-process, the workers share the population
                    for w in workers:
                        w.set_weights(weights, session.trainer.learner.updates)
                    continue
                break
            session.log_training()
    except KeyboardInterrupt:
        stopped_by = "interrupted"
    session.write_checkpoint()
    session.log_training(force=True)
    return session.result(stopped_by or "done")

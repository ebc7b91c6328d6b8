"""Turns: the rollout workers and the trainer of one session, called in turn in one process.

Each round, every worker collects ``chunk_steps`` steps of all its worlds, the trainer takes
the data and runs the updates it is owed (one per ``car_steps_per_update`` car-steps), and at
each epoch end the weights go to every worker. :func:`run_inprocess` runs the rounds in this
process (``cluster.runner=inprocess``, the tests); on Ray, with ``cluster.colocate``, the learner
actor runs them (``ray_runner.LearnerActor.take_turns``): on 1-2 cores the learner then has every
core for its update and the rollout takes its turn between, instead of stalling the update's
threads from beside it (docs/speed.md).
"""

from __future__ import annotations

import time

from sophy.orchestration.run_session import RunResult, RunSession


class Turns:
    """The session's workers, built here, and one round of collect-then-train at a time."""

    def __init__(self, session: RunSession):
        self.session = session
        self.workers = [session.make_worker(i) for i in range(session.spec.cluster.rollout_workers)]
        self._send(session.trainer.learner.policy_weights())

    def _send(self, weights: dict) -> None:
        for w in self.workers:  # in one process the workers share the session's population
            w.set_weights(weights, self.session.trainer.learner.updates)

    def round(self) -> None:
        s = self.session
        for w in self.workers:
            chunk = w.collect(s.spec.trainer.chunk_steps, s.next_task)
            s.add_data(chunk.transitions, chunk.car_steps)
            s.handle_reports(chunk.reports)
            s.add_timers(chunk.timers)
        while True:
            out = s.train()
            if not out["epoch_ended"]:
                break
            weights, _ = s.end_epoch()
            self._send(weights)
        s.log_training()

    def run_for(self, seconds: float) -> str | None:
        """Rounds until ``seconds`` have passed or the run should stop; the stop reason or None."""
        end = time.perf_counter() + seconds
        while (stopped_by := self.session.should_stop()) is None and time.perf_counter() < end:
            self.round()
        return stopped_by


def run_inprocess(session: RunSession) -> RunResult:
    turns = Turns(session)
    stopped_by = None
    try:
        while (stopped_by := session.should_stop()) is None:
            turns.round()
    except KeyboardInterrupt:
        stopped_by = "interrupted"
    session.write_checkpoint()
    session.log_training(force=True)
    return session.result(stopped_by or "done")

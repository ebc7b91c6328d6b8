"""The rollout worker: worlds of up to 20 cars, each world running its own task.

Each step drives every agent car with one batched policy forward pass (sampled actions in
training tasks, the squashed mean in evals, uniform random in the warm-up) and every opponent
with its driver. N-step transitions go to the replay table of the world's scenario; eval worlds
produce no training data, only a report (lap times, off-course and wall time, collisions,
passes) and, on a loss of control, the launch point recorded shortly before it.

The loop that uses it (in-process or inside a Ray actor)::

    worker.set_weights(weights, version)
    chunk = worker.collect(n_steps, next_task)   # next_task(worker_id) -> Task, per world
    replay.add(table, batch) for table, batch in chunk.transitions.items()
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from sophy.agent.config import QRSACConfig
from sophy.agent.policy import Policy
from sophy.core.batch import TransitionBatch
from sophy.env.config import EnvConfig
from sophy.env.rewards import COMPONENTS, RewardConfig
from sophy.replay.nstep import NStepWriter
from sophy.scenarios.launch import WorldLaunch, plan_demo, plan_eval, plan_from_points, plan_scenario, plan_warmup
from sophy.scenarios.opponents import Population
from sophy.race import Lineup, Race
from sophy.scenarios.spec import ScenarioMix
from sophy.scenarios.tasks import DEMO, EVAL, MISTAKE, TRAIN, WARMUP, Task
from sophy.scenarios.hybrid import Proposer
from sophy.scenarios.teacher import fastest_clean_pace, make_teacher
from sophy.sim.car import CarParams
from sophy.sim.ai import BuiltinAI
from sophy.sim.reference import reference_lap
from sophy.sim.track import Track
from sophy.sim.world import STEP_DT

LOSS_OF_CONTROL_RAD = 0.8  # heading this far from the centre line counts as a spin
LEARNING_KINDS = (TRAIN, MISTAKE, WARMUP, DEMO)  # tasks whose transitions go to the replay


EVAL_COUNTS = ("collisions", "at_fault_collisions", "passes", "clean_passes")  # per agent car, from RaceStats


@dataclass
class TaskReport:
    kind: str
    scenario: str
    epoch: int
    policy_version: int
    car_steps: int
    metrics: dict[str, float] = field(default_factory=dict)
    mistakes: list[dict] = field(default_factory=list)
    eval_group: int = 0  # an eval's part: its group and how many parts (worlds) the group has
    eval_parts: int = 1


#: How the metrics of an eval's parts combine (:func:`merge_eval_metrics`): summed, the least,
#: the first part's; any other metric is a per-car mean, weighted by the parts' cars.
EVAL_SUMS = ("laps", "cars", "invalid_laps", "lost_control", "actor_laps", "actor_cars")
EVAL_MIN = ("best_lap_s", "actor_best_lap_s")
EVAL_SAME = ("opponents",)


def merge_eval_metrics(parts: list[dict[str, float]]) -> dict[str, float]:
    """One eval's report from the reports of its worlds: counts summed, the best lap the least,
    per-car figures (and the clean share) weighted by each part's cars, the mean lap by its laps."""
    if len(parts) == 1:
        return dict(parts[0])
    cars = np.array([p["cars"] for p in parts], float)
    laps = np.array([p["laps"] for p in parts], float)
    out: dict[str, float] = {}
    for key in parts[0]:
        values = np.array([p[key] for p in parts], float)
        if key in EVAL_SUMS:
            out[key] = float(values.sum())
        elif key in EVAL_MIN:
            finite = values[np.isfinite(values)]
            out[key] = float(finite.min()) if finite.size else float("nan")
        elif key in EVAL_SAME:
            out[key] = float(values[0])
        elif key == "mean_lap_s":
            out[key] = float((values[laps > 0] * laps[laps > 0]).sum() / laps.sum()) if laps.sum() else float("nan")
        elif key.startswith("actor_") and "actor_cars" in parts[0]:  # the actor-only cars' own figures
            weight = np.array([p["actor_cars"] for p in parts], float)
            finite = np.isfinite(values) & (weight > 0)
            out[key] = float((values[finite] * weight[finite]).sum() / weight[finite].sum()) if finite.any() else float("nan")
        else:
            out[key] = float((values * cars).sum() / max(cars.sum(), 1.0))
    return out


@dataclass
class MistakePoint:
    """Where an eval car was shortly before it lost control: a launch point for mistake learning."""

    s: float
    lateral: float
    speed: float
    heading: float


@dataclass
class TaskStats:
    """What one world's task has gathered so far: reward sums of training tasks, and the laps,
    times and mistakes of evals."""

    version: int  # the policy version that drove it
    reward: np.ndarray = field(default_factory=lambda: np.zeros(len(COMPONENTS) + 1))  # per component, then the total
    steps: int = 0  # agent car-steps summed into ``reward``
    laps: list[float] = field(default_factory=list)  # valid lap times
    clean_cars: set[int] = field(default_factory=set)  # cars with at least one valid lap
    invalid_laps: int = 0
    off_course_s: float = 0.0  # summed over the agent cars
    wall_s: float = 0.0
    flagged: set[int] = field(default_factory=set)  # cars whose loss of control is recorded
    mistakes: list[MistakePoint] = field(default_factory=list)
    # a proposal run: steps with a teacher candidate, and those of them that took the policy's
    proposed: int = 0
    chosen_rl: int = 0


@dataclass
class Chunk:
    transitions: dict[str, TransitionBatch]
    car_steps: int
    reports: list[TaskReport]
    timers: dict[str, float]


class RolloutWorker:
    def __init__(
        self,
        worker_id: int,
        track: Track,
        car: CarParams,
        reward: RewardConfig,
        env: EnvConfig,
        mix: ScenarioMix,
        population: Population | None,
        algo: QRSACConfig,
        n_worlds: int,
        n_cars: int,
        pid_speed_default: float = 0.85,
        ai_pace: tuple[float, float] = (0.84, 0.92),
        mistake_lookback_s: float = 2.0,
        warmup_speed_mph: tuple[float, float] = (0.0, 60.0),
        stuck_reset_s: float = 5.0,
        eval_laps: int = 1,
        demo_pace: tuple[float, float] = (0.9, 1.0),
        teacher_pace: float | None = None,
        teacher_clear_m: float = 0.0,
        seed: int = 0,
    ):
        self.worker_id = worker_id
        self.stuck_reset_s = stuck_reset_s
        self.eval_laps = eval_laps
        self.track, self.car, self.mix, self.env = track, car, mix, env
        self.ref = reference_lap(track, car)
        self.race = Race(track, car, n_worlds, n_cars, reward, self.ref, features=env.features, delay=env.delay,
                         seed=seed, driver_seed=seed + 11)
        self.world = self.race.world  # read only: the race launches, drives and parks its cars
        # Demonstrations: the built-in AI drives agent cars of demo worlds (their transitions are
        # recorded like the policy's); a separate instance, so opponents keep their own paces.
        self.demo_ai = BuiltinAI(self.world, ref=self.ref, seed=seed + 19)
        self.demo_pace = demo_pace
        self._init_teacher(algo, teacher_pace, teacher_clear_m)
        self.population = population
        self.obs_dim = self.race.obs_dim
        self.policy = Policy(self.obs_dim, 2, algo, seed=seed + 13)
        #: each eval world's driver: the weights at its launch, frozen for the whole eval (an eval
        #: spans more updates than an epoch: new weights mid-lap would mix several drivers)
        self.eval_policies: dict[int, Policy] = {}
        self.writer = NStepWriter(self.world.n, self.obs_dim, 2, algo.n_step, algo.gamma)
        self.rng = np.random.default_rng(seed + 17)
        self.ai_pace = ai_pace
        self.warmup_speed_mph = warmup_speed_mph
        n, w = self.world.n, n_worlds
        self.obs = np.zeros((n, self.obs_dim), np.float32)
        self.tasks: list[Task | None] = [None] * w
        self.task_time = np.zeros(w)
        self.task_steps = np.zeros(w, np.int64)
        self.start_distance = np.zeros(n)
        self.lookback = max(1, int(round(mistake_lookback_s / STEP_DT)))
        self.history = np.zeros((self.lookback, n, 4))  # s, lateral, speed, heading_rel
        self._stats: list[TaskStats] = [TaskStats(0) for _ in range(w)]
        self._actor_stats: list[TaskStats] = [TaskStats(0) for _ in range(w)]  # the actor-only eval cars
        self.car_steps_total = 0
        self._t = 0
        self.stuck_s = np.zeros(n)  # time each car has been off course or crawling
        self.race_stats = self.race.stats  # collisions, fouls, passes (the race counts every step)

    def _init_teacher(self, algo: QRSACConfig, teacher_pace: float | None, teacher_clear_m: float) -> None:
        """The teacher in its role (``algo.teacher_role``): the labeller, or the proposer."""
        # The teacher's labels (algo.imitates): a noiseless AI that labels every learning car's
        # state with its own action (sophy/scenarios/teacher.py); it never drives a car.
        self.teacher = make_teacher(self.world, self.ref, teacher_pace) if algo.imitates else None
        # The teacher as a proposal (algo.teacher_role: proposal; sophy/scenarios/hybrid.py): its
        # candidates in each driven car's state, chosen among by the critics; kept per car from
        # the end of a step, where they are also the candidates at the transitions' next state.
        # A residual run (algo.teacher_role: residual) drives clip(teacher + scale x policy) with
        # the same teacher's actions.
        self.proposer = None
        self.residual = algo.residual
        if algo.proposes or algo.residual:
            pace = fastest_clean_pace(self.track, self.car).pace if teacher_pace is None else teacher_pace
            self.proposer = Proposer(self.world, self.ref, pace, algo.proposal_paces if algo.proposes else [1.0])
            self.proposals = np.full((self.world.n, self.proposer.count, 2), np.nan, np.float32)
        self.fresh = np.zeros(self.world.n, bool)  # proposals of the car's present state
        #: eval cars driven by the actor alone (a proposal run's evals: every other car)
        self.actor_only = np.zeros(self.world.n, bool)
        self.soft_choice = algo.proposal_temperature > 0
        self.teacher_clear_m = teacher_clear_m  # > 0: no label or proposal for a car with another this close

    # ------------------------------------------------------------------ control
    def set_weights(self, weights: dict, version: int) -> None:
        self.policy.load_weights(weights, version)

    @property
    def version(self) -> int:
        return self.policy.version

    def _launch(self, w: int, task: Task) -> None:
        c = self.world.n_cars
        cars = w * c + np.arange(c)
        rng = np.random.default_rng(task.seed)
        spec = None
        if task.kind == WARMUP:
            plan = plan_warmup(self.track, c, rng, self.warmup_speed_mph)
        elif task.kind == EVAL:
            n_agents = c if task.eval_opponents == 0 else c // (1 + task.eval_opponents)
            plan = plan_eval(self.track, self.ref, c, n_agents, task.eval_opponents, rng)
        elif task.kind == MISTAKE:
            plan = plan_from_points(task.points, c)
        elif task.kind == DEMO:
            plan = plan_demo(self.track, self.ref, c, rng)
        else:
            spec = self.mix.get(task.scenario)
            plan = plan_scenario(spec, self.track, self.ref, c, rng)
        # 1v0 worlds (time trials, warm-up, evals without opponents, mistake replays) are ghosts:
        # the cars sharing the world never touch or draft each other.
        alone = task.kind in (WARMUP, MISTAKE, DEMO) or (task.kind == EVAL and task.eval_opponents == 0) or (
            spec is not None and spec.opponents == 0 and spec.agents == 1)
        self._apply(w, cars, plan, spec, rng, task, alone)
        self.tasks[w] = task
        self.task_time[w] = 0.0
        self.task_steps[w] = 0
        self.start_distance[cars] = self.world.distance_m[cars]
        self._stats[w] = TaskStats(self.version)
        self._actor_stats[w] = TaskStats(self.version)
        if task.kind == EVAL:
            self.eval_policies[w] = self.policy.frozen_copy()
        else:
            self.eval_policies.pop(w, None)
        self.fresh[cars] = False
        # a proposal run's evals drive every other car by the actor alone: each eval reports both
        hybrid = self.proposer is not None and not self.residual
        self.actor_only[cars] = (task.kind == EVAL and hybrid) & (np.arange(c) % 2 == 1)

    def _apply(self, w: int, cars: np.ndarray, plan: WorldLaunch, spec, rng, task: Task, ghost: bool) -> None:
        world = self.world
        self.writer.clear(cars)
        agent_obs = self.race.launch(cars, plan.s, plan.lateral, plan.speed, plan.heading, active=plan.active,
                                     agent=plan.agent, ghost=ghost)
        if task.kind == DEMO:
            self.demo_ai.resample(np.isin(np.arange(world.n), cars))
            self.demo_ai.pace[cars] = rng.uniform(*self.demo_pace, cars.size)
        self.race.seat(cars, self._lineup(cars[plan.active & ~plan.agent], spec, rng, task))
        self.obs[cars] = 0.0
        self.obs[cars[plan.agent]] = agent_obs
        self.history[:, cars] = np.stack([world.s[cars], world.lateral[cars], self.race.speed()[cars],
                                          np.zeros(cars.size)], axis=1)[None]

    def _lineup(self, opp: np.ndarray, spec, rng, task: Task) -> Lineup:
        """The opponents' drivers: the built-in AI in evals and by default, else the scenario's
        kind (PID drivers on set lines, or a draw from the population)."""
        if not opp.size:
            return Lineup()
        kind = "ai" if (task.kind == EVAL or spec is None) else spec.opponent_kind
        pace = spec.ai_pace if (spec is not None and spec.ai_pace is not None) else self.ai_pace
        if kind == "pid":
            offsets = rng.choice(np.asarray(spec.pid_offsets_m, float), size=opp.size)
            idx = (self.world.s[opp] / self.track.ds_m).astype(int) % self.track.n_points
            return Lineup.of(pid=(opp, offsets, spec.pid_speed_frac * self.ref.speed[idx]))
        if kind == "population" and self.population is not None:
            keys, probs = self.population.choices()
            draws = rng.choice(len(keys), size=opp.size, p=probs)
            ai = opp[np.array([keys[d] == "ai" for d in draws])]
            policies = [(opp[draws == d], self.population.policy(keys[d], seed=task.seed))
                        for d in set(draws.tolist()) - {keys.index("ai")}]
            return Lineup.of(ai=(ai, rng.uniform(*pace, ai.size)), policies=policies)
        return Lineup.of(ai=(opp, rng.uniform(*pace, opp.size)))

    # ------------------------------------------------------------------ collect
    def collect(self, n_steps: int, next_task) -> Chunk:
        """Run ``n_steps`` steps of every world; ``next_task(worker_id)`` supplies new tasks."""
        timers = {"rollout_policy": 0.0, "rollout_teacher": 0.0, "rollout_env": 0.0, "rollout_write": 0.0}
        out_batches: dict[str, list[TransitionBatch]] = {}
        reports: list[TaskReport] = []
        world = self.world
        c = world.n_cars
        for w in range(world.n_worlds):
            if self.tasks[w] is None:
                self._launch(w, next_task(self.worker_id))
        car_steps = 0
        for _ in range(n_steps):
            t0 = time.perf_counter()
            cars = self.race.agent_cars
            kinds = np.array([self.tasks[w].kind for w in range(world.n_worlds)])
            car_kind = kinds[cars // c]
            actions, exploit, t_teacher, t_choice = self._act(cars, car_kind)
            t_label = time.perf_counter()
            labels = self._labels(cars, exploit)
            t1 = time.perf_counter()
            timers["rollout_teacher"] += t1 - t_label + t_choice - t_teacher
            step = self.race.step(actions)
            self.task_time += STEP_DT
            self.task_steps += 1
            t2 = time.perf_counter()
            next_proposals = self._propose_after_step(cars, car_kind) if self.proposer is not None else None
            t_proposed = time.perf_counter()
            timers["rollout_teacher"] += t_proposed - t2
            self._update_stuck(cars)
            done_world = self._task_done()
            truncated = done_world[cars // c]
            relaunch = self._relaunch_mask(cars, car_kind) & ~truncated
            self._record(cars, car_kind, actions, step, truncated | relaunch, out_batches, labels, next_proposals)
            self._observe_eval(cars, car_kind, step)
            self.obs[cars] = step.obs
            if relaunch.any():
                self._relaunch(cars[relaunch])
            car_steps += cars.size
            t3 = time.perf_counter()
            timers["rollout_policy"] += t_teacher - t0
            timers["rollout_env"] += t2 - t1
            timers["rollout_write"] += t3 - t_proposed
            for w in np.flatnonzero(done_world):
                reports.append(self._report(int(w)))
                self._launch(int(w), next_task(self.worker_id))
        self.car_steps_total += car_steps
        return Chunk({k: TransitionBatch.concat(v) for k, v in out_batches.items()}, car_steps, reports, timers)

    def _choose(self, cars: np.ndarray, actions: np.ndarray, explore: np.ndarray, hybrid_eval: np.ndarray) -> None:
        """The hybrid's choice, in place in ``actions``: for each training car (``explore``) and
        each eval car it drives (``hybrid_eval``), the better of the policy's action and the
        teacher's candidates by the critics (soft in training with a temperature, hard in evals);
        the counts of each world's choices go to its stats."""
        chooses = explore | hybrid_eval
        if not chooses.any():
            return
        self._refresh(cars[chooses])
        world_of_car = cars // self.world.n_cars
        groups = [(explore, self.policy, self.soft_choice)] + [
            (hybrid_eval & (world_of_car == w), frozen, False) for w, frozen in self.eval_policies.items()]
        for mask, policy, soft in groups:
            if not mask.any():
                continue
            picked, index = policy.choose(self.obs[cars[mask]], actions[mask], self.proposals[cars[mask]], soft)
            actions[mask] = picked
            has = ~np.isnan(self.proposals[cars[mask], :, 0]).all(axis=1)
            world_of = cars[mask] // self.world.n_cars
            for w in np.unique(world_of[has]):
                sel = has & (world_of == w)
                st = self._stats[w]
                st.proposed += int(sel.sum())
                st.chosen_rl += int((index[sel] == 0).sum())

    def _act(self, cars: np.ndarray, car_kind: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """This step's actions of the agent cars: the policy's (sampled in training, each eval's
        frozen weights' mean in evals) and the teacher's hybrid or residual on them; random in
        the warm-up, the built-in AI's in demos. Also the eval mask, and the clock at the start
        and end of the teacher's part."""
        c = self.world.n_cars
        actions = np.zeros((cars.size, 2), np.float32)
        explore = np.isin(car_kind, (TRAIN, MISTAKE))
        exploit = car_kind == EVAL
        warm = car_kind == WARMUP
        demo = car_kind == DEMO
        if explore.any():
            actions[explore] = self.policy.act_mixed(self.obs[cars[explore]], np.ones(int(explore.sum()), bool))
        for w, frozen in self.eval_policies.items():  # each eval's own weights
            rows = exploit & (cars // c == w)
            if rows.any():
                actions[rows] = frozen.act_mixed(self.obs[cars[rows]], np.zeros(int(rows.sum()), bool))
        t_teacher = time.perf_counter()
        if self.residual:
            self._add_residual(cars, actions, explore | exploit)
        elif self.proposer is not None:
            self._choose(cars, actions, explore, exploit & ~self.actor_only[cars])
        t_choice = time.perf_counter()
        if warm.any():
            actions[warm] = self.rng.uniform(-1.0, 1.0, (int(warm.sum()), 2))
        if demo.any():
            actions[demo] = self.demo_ai.actions(cars[demo]).reshape(-1, 2)[cars[demo]]
        return actions, exploit, t_teacher, t_choice

    def _add_residual(self, cars: np.ndarray, actions: np.ndarray, driven: np.ndarray) -> None:
        """A residual run's executed actions, in place: ``clip(teacher + scale x policy)`` for
        every car the policy drives (``sophy.agent.proposal.residual_action``)."""
        if not driven.any():
            return
        rows = cars[driven]
        self._refresh(rows)
        actions[driven] = self.policy.on_teacher(self.proposals[rows, 0], actions[driven])

    def _refresh(self, rows: np.ndarray) -> None:
        """The teacher's candidates of the cars ``rows`` whose present state has none yet."""
        stale = rows[~self.fresh[rows]]
        if stale.size:
            self.proposals[stale] = self._proposals_of(stale)
            self.fresh[stale] = True

    def _proposals_of(self, cars: np.ndarray) -> np.ndarray:
        """The teacher's candidates ``[len(cars), P, 2]`` in the cars' present states; NaN for a
        car in traffic when ``teacher_clear_m`` is set."""
        out = self.proposer.actions(cars)
        if self.teacher_clear_m > 0:
            out[~clear_of_traffic(self.world, self.teacher_clear_m)[cars]] = np.nan
        return out

    def _propose_after_step(self, cars: np.ndarray, car_kind: np.ndarray) -> np.ndarray:
        """The teacher's candidates in the state each car reached: the learning cars' (the
        candidates at their transitions' next state, ``[cars, P, 2]``, NaN for other cars) and
        the hybrid eval cars' (kept for the next step's choice with the learning cars')."""
        learning = np.isin(car_kind, LEARNING_KINDS)
        wanted = cars[learning | ((car_kind == EVAL) & ~self.actor_only[cars])]
        if wanted.size:
            self.proposals[wanted] = self._proposals_of(wanted)
            self.fresh[wanted] = True
        out = np.full((cars.size, *self.proposals.shape[1:]), np.nan, np.float32)
        out[learning] = self.proposals[cars[learning]]
        return out

    def _labels(self, cars: np.ndarray, exploit: np.ndarray) -> np.ndarray | None:
        """The teacher's action in each car's present state (the label of this step's obs), NaN
        for eval cars (never labelled nor recorded) and, with ``teacher_clear_m``, for cars in
        traffic; None without a teacher or when every car is an eval car. A residual run's labels
        are its teacher's actions, the base its actor learns a residual on."""
        if self.residual and not exploit.all():
            self._refresh(cars[~exploit])
            labels = self.proposals[cars, 0].copy()
            labels[exploit] = np.nan
            return labels
        if self.teacher is None or exploit.all():
            return None
        labels = self.teacher.actions(cars).reshape(-1, 2)[cars].astype(np.float32)
        labels[exploit] = np.nan
        if self.teacher_clear_m > 0:
            labels[~clear_of_traffic(self.world, self.teacher_clear_m)[cars]] = np.nan
        return labels

    def _update_stuck(self, cars: np.ndarray) -> None:
        world = self.world
        bad = world.off_course[cars] | (self.race.speed()[cars] < 3.0)
        self.stuck_s[cars] = np.where(bad, self.stuck_s[cars] + STEP_DT, 0.0)

    def _relaunch_mask(self, cars: np.ndarray, car_kind: np.ndarray) -> np.ndarray:
        """Training cars stuck off course or stopped for ``stuck_reset_s`` in ghost (1v0) worlds:
        their trajectory is cut (it still bootstraps) and they restart elsewhere."""
        if self.stuck_reset_s <= 0:
            return np.zeros(cars.size, bool)
        ghost = self.world.ghost[cars // self.world.n_cars]
        return ghost & np.isin(car_kind, LEARNING_KINDS) & (self.stuck_s[cars] >= self.stuck_reset_s)

    def _relaunch(self, cars: np.ndarray) -> None:
        world, k = self.world, cars.size
        s = self.rng.uniform(0, self.track.length_m, k)
        idx = (s / self.track.ds_m).astype(int) % self.track.n_points
        lateral = self.ref.offset[idx] + self.rng.uniform(-1, 1, k)
        speed = self.rng.uniform(0.3, 0.9, k) * self.ref.speed[idx]
        self.obs[cars] = self.race.launch(cars, s, lateral, speed, self.rng.normal(0, 0.02, k))
        self.writer.clear(cars)
        self.fresh[cars] = False
        self.stuck_s[cars] = 0.0
        self.start_distance[cars] = world.distance_m[cars]

    def _task_done(self) -> np.ndarray:
        done = np.zeros(self.world.n_worlds, bool)
        for w, task in enumerate(self.tasks):
            if self.task_time[w] >= task.time_limit_s - 1e-9:
                done[w] = True
                continue
            cars = self.race.agent_cars[self.race.agent_world == w]
            if not cars.size:
                continue
            stuck = self.stuck_s[cars] >= max(self.stuck_reset_s, 1e-9)
            if task.kind == EVAL:
                # an eval ends early once every agent car has its laps or is stuck for good; a
                # proposal run's actor-only cars do not hold it (a crawling actor would to the limit)
                finished = stuck | (self.world.laps_completed[cars] >= self.eval_laps)
                deployed = ~self.actor_only[cars]
                done[w] = bool(np.all(finished[deployed] if deployed.any() else finished))
            elif not self.world.ghost[w] and self.stuck_reset_s > 0 and np.all(stuck):
                done[w] = True  # every agent of a race world is stuck: the task ends
            elif task.distance_limit_m is not None:
                driven = self.world.distance_m[cars] - self.start_distance[cars]
                done[w] = bool(np.all(driven >= task.distance_limit_m))
        return done

    def _record(self, cars, car_kind, actions, step, truncated, out_batches, labels=None, next_proposals=None) -> None:
        world = self.world
        training = np.isin(car_kind, LEARNING_KINDS)
        if not training.any():
            return
        active = training  # the writer takes the cars' rows and indices, not full scatters
        delayed = np.asarray(step.info["delayed"], bool)
        if self.env.filter_delayed and delayed.any():
            self.writer.clear(cars[delayed])  # windows holding a delayed step are dropped
            active = training & ~delayed
        batch = self.writer.add(self.obs[cars], actions, step.reward, step.obs, np.zeros(cars.size, bool), truncated,
                                active, teacher_action=labels, next_proposals=next_proposals, streams=cars)
        if len(batch) == 0:
            return
        stream_world = self.writer.last_streams // world.n_cars
        worlds = np.unique(stream_world)
        names = [self.tasks[w].scenario for w in worlds]
        if len(set(names)) == 1:  # every row to one table (a time trial's step): no split
            out_batches.setdefault(names[0], []).append(batch)
        else:
            for name in sorted(set(names)):
                rows = np.isin(stream_world, worlds[[n == name for n in names]])
                out_batches.setdefault(name, []).append(batch.rows(rows))
        # reward components of training worlds, for the logs
        car_world = cars // world.n_cars
        parts = np.stack([step.components[k] for k in COMPONENTS] + [step.reward])  # [components + total, cars]
        for w in np.unique(car_world[training]):
            sel = car_world == w
            st = self._stats[w]
            st.reward += parts[:, sel].sum(axis=1)
            st.steps += int(sel.sum())

    def _observe_eval(self, cars, car_kind, step) -> None:
        ev = car_kind == EVAL
        if not ev.any():
            return  # the lookback ring only serves evals; a launch fills it for the new cars
        world = self.world
        c = world.n_cars
        state = np.stack([world.s, world.lateral, self.race.speed(),
                          np.angle(np.exp(1j * (world.state.yaw - world.track_heading)))], axis=1)
        slot = self._t % self.lookback  # the ring holds the last `lookback` steps of every car
        oldest = self.history[slot].copy()
        self.history[slot] = state
        self._t += 1
        for w in np.unique(cars[ev] // c):
            in_world = (cars // c) == w
            for stats, group in ((self._stats, ~self.actor_only[cars]), (self._actor_stats, self.actor_only[cars])):
                if (in_world & group).any():
                    self._observe_group(stats[w], cars, in_world & group, step, state, oldest, w)

    def _observe_group(self, st: TaskStats, cars, sel, step, state, oldest, w: int) -> None:
        """One eval world's laps, time off and losses of control of the cars ``cars[sel]``."""
        agents = cars[sel]
        info = step.info
        laps = info["lap_completed"][sel] & info["lap_valid"][sel]
        st.laps.extend(info["last_lap_time"][sel][laps].tolist())
        st.clean_cars.update(agents[laps].tolist())
        st.invalid_laps += int((info["lap_completed"][sel] & ~info["lap_valid"][sel]).sum())
        st.off_course_s = float(info["off_course_time"][sel].sum())
        st.wall_s = float(info["wall_time"][sel].sum())
        lost = info["off_course"][sel] | info["wall_contact"][sel] | (np.abs(state[agents, 3]) > LOSS_OF_CONTROL_RAD)
        for k in np.flatnonzero(lost):
            car = int(agents[k])
            if car not in st.flagged and self.task_steps[w] > self.lookback:
                st.flagged.add(car)
                s, lat, v, hdg = oldest[car]
                st.mistakes.append(MistakePoint(float(s), float(lat), float(v), float(hdg)))

    def _report(self, w: int) -> TaskReport:
        task, st = self.tasks[w], self._stats[w]
        in_world = self.race.agent_cars[self.race.agent_world == w]
        agents = in_world[~self.actor_only[in_world]]  # the driver evals report: the hybrid where one drives
        cars = max(len(agents), 1)
        metrics: dict[str, float] = {}
        if task.kind == EVAL:
            metrics.update({
                "laps": float(len(st.laps)),
                "cars": float(len(agents)),
                # consistency: the share of the eval's agent cars with at least one clean lap
                "clean_share": len(st.clean_cars) / cars,
                "best_lap_s": float(min(st.laps)) if st.laps else float("nan"),
                "mean_lap_s": float(np.mean(st.laps)) if st.laps else float("nan"),
                "invalid_laps": float(st.invalid_laps),
                "off_course_s": st.off_course_s / cars,
                "wall_s": st.wall_s / cars,
                **{k: float(v.sum()) / cars for k, v in self.race_stats.per_car(agents).items() if k in EVAL_COUNTS},
                "distance_m": float(np.mean(self.world.distance_m[agents] - self.start_distance[agents])) if agents.size else 0.0,
                "opponents": float(task.eval_opponents),
                "lost_control": float(len(st.mistakes)),
            })
            actor = in_world[self.actor_only[in_world]]
            if self.proposer is not None and not self.residual:
                metrics["rl_share"] = st.chosen_rl / st.proposed if st.proposed else float("nan")
            if actor.size:  # a proposal run's eval: the actor alone on every other car
                ast = self._actor_stats[w]
                metrics.update({
                    "actor_laps": float(len(ast.laps)), "actor_cars": float(actor.size),
                    "actor_clean_share": len(ast.clean_cars) / actor.size,
                    "actor_best_lap_s": float(min(ast.laps)) if ast.laps else float("nan"),
                    "actor_mean_lap_s": float(np.mean(ast.laps)) if ast.laps else float("nan"),
                    "actor_off_course_s": ast.off_course_s / actor.size,
                })
        elif st.steps:
            for i, k in enumerate(COMPONENTS):
                metrics[f"reward_{k}"] = float(st.reward[i] / st.steps)
            metrics["reward"] = float(st.reward[-1] / st.steps)
            if st.proposed:
                metrics["acting_rl_share"] = st.chosen_rl / st.proposed
        mistakes = st.mistakes + self._actor_stats[w].mistakes
        return TaskReport(task.kind, task.scenario, task.epoch, st.version, int(self.task_steps[w] * max(len(in_world), 1)),
                          metrics, [dataclasses.asdict(m) for m in mistakes], task.eval_group, task.eval_parts)


def clear_of_traffic(world, clear_m: float) -> np.ndarray:
    """Per car of ``world``: whether no other active car of its world is within ``clear_m``
    metres of it along the track, ahead or behind."""
    s = world.state.s.reshape(world.n_worlds, world.n_cars)
    active = world.active.reshape(world.n_worlds, world.n_cars)
    gap = np.abs(world.track.along_gap(s[:, None, :], s[:, :, None]))  # [w, i, j]
    near = (gap < clear_m) & active[:, None, :]
    near[:, np.arange(world.n_cars), np.arange(world.n_cars)] = False
    return ~near.any(axis=2).reshape(-1)

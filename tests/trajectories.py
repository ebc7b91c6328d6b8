"""Recorded simulator trajectories: the check that the physics (and the built-in AI's decisions)
stay what they were recorded as (``data/trajectories_racing_ai.npz``, recorded when the
built-in AI became a racer; its random-action runs are bitwise those recorded on 601b5ca, when
the simulator still had two paths).

Each shipped track: two worlds of 20 cars on a tight, staggered grid, 10 s (100 agent steps).
World 1 is a ghost world (no contacts, no slipstream), one car retires at 3 s, and every car's
action reaches it after a random input delay (held actions for 0-6 frames). Two drivers:

- ``ai``: the built-in AI drives every car, exactly its actions (they are recorded too, so its
  decisions are checked as well as the physics);
- ``ai_mixed``: the same with a wide spread of pace between the cars (``skill_std`` 0.08), so
  they catch each other: the AI's traffic rules (following, pulling out to pass, holding a lane
  alongside) decide, and its passing side is recorded too;
- ``random``: smoothed random actions with a forward bias, so cars touch, hit walls and leave
  the track.

Only the simulator's public API is used (``World``, ``reset``, ``deactivate``, ``step``,
``BuiltinAI.actions``), so the same code records on the old commit and replays on the new one:
``python tests/trajectories.py OUT.npz`` writes the file.
"""

from __future__ import annotations

import sys

import numpy as np

STEPS = 100
EVERY = 10  # the states recorded every this many steps
FLOATS = ("x", "y", "yaw", "vx", "vy", "yaw_rate", "steer", "ax", "ay", "s", "lateral", "distance_m", "slipstream",
          "off_course_time", "wall_time")
TYRES = ("tyre_load", "slip_angle", "slip_ratio")  # recorded in the last step only
EXACT = ("track_index", "tyre_out", "off_course", "wall_contact", "contact", "contact_kind", "laps_completed")
DRIVERS = ("ai", "ai_mixed", "random")
N_CARS = 20  # cars per world; world 1 is a ghost world


def _field(world, name):
    return getattr(world.state, name) if hasattr(world.state, name) else getattr(world, name)


def record(track_name: str, driver: str, seed: int = 0, start_ulps: int = 0, car=None) -> dict[str, np.ndarray]:
    """The arrays of one run, keyed ``NAME@STEP`` (and ``actions`` for every step).

    ``start_ulps`` moves every car's start (place, lateral offset, speed) that many floats up
    (``np.nextafter``, what a CPU's different rounding does to a state); ``car`` replaces the
    track's car (a changed constant).
    """
    from sophy.sim.car import get_car
    from sophy.sim.ai import BuiltinAI
    from sophy.sim.ai.limits import ai_limit
    from sophy.sim.track_io import get_track
    from sophy.sim.world import World

    track = get_track(track_name)
    world = World(track, car or get_car(track.default_car), 2, N_CARS)
    rng = np.random.default_rng(seed)
    i = np.arange(20)
    s = np.stack([-8.0 * i - 30.0, -8.0 * i - 34.0])
    lateral = np.tile(np.where(i % 2 == 0, 1.8, -1.8), (2, 1))
    speed = np.tile(np.linspace(45.0, 25.0, 20), (2, 1))
    for _ in range(start_ulps):
        s, lateral, speed = (np.nextafter(a, np.inf) for a in (s, lateral, speed))
    world.ghost[1] = True
    world.reset(np.ones((2, 20), bool), s, lateral, speed)
    # The AI drives the track's own car's limit (the one the repository ships) whatever ``car``
    # is: a changed constant then moves the physics alone, and needs no limit learned for it.
    limit = ai_limit(track, get_car(track.default_car))
    ai = BuiltinAI(world, skill_std=0.08 if driver == "ai_mixed" else 0.015, seed=seed, speed=limit.speed)
    out: dict[str, np.ndarray] = {}
    actions_seen = []
    held = np.zeros((2, 20, 2))
    noise = np.zeros((2, 20, 2))
    for step in range(STEPS):
        if step == 30:
            world.deactivate(np.eye(2, 20, 5, dtype=bool))
        if driver.startswith("ai"):
            actions = np.asarray(ai.actions(), np.float64).copy()
        else:
            noise = 0.7 * noise + 0.3 * rng.uniform(-1.0, 1.0, (2, 20, 2))
            actions = np.clip(noise + np.array([0.0, 0.5]), -1.0, 1.0)
        hold = rng.integers(0, 7, 40)
        world.step(actions, held_actions=held, hold_frames=hold)
        held = actions
        actions_seen.append(actions)
        if (step + 1) % EVERY == 0:
            for name in FLOATS + EXACT + (TYRES if step + 1 == STEPS else ()):
                out[f"{name}@{step + 1}"] = np.array(_field(world, name))
            if driver.startswith("ai"):
                out[f"pass_side@{step + 1}"] = ai.pass_side.copy()
    out["actions"] = np.stack(actions_seen)
    out["energy_gaining_contacts"] = np.array(world.energy_gaining_contacts)
    return out


def record_all() -> dict[str, np.ndarray]:
    from sophy.sim.track_io import track_names

    return {f"{t}/{d}/{k}": v for t in track_names() for d in DRIVERS for k, v in record(t, d).items()}


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], **record_all())

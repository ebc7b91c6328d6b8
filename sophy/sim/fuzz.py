"""Fuzzing the world: packs of cars on random inputs, checked for the simulator's invariants.

:func:`fuzz` launches every world as a pack (cars within 60 m of each other, anywhere across the
track, all at one random speed up to ``max_speed_mps``), drives them with random steering and
mostly full throttle, relaunches the packs every ``relaunch_steps``, and counts breaches:

- ``nan``: car-steps with a non-finite state;
- ``wall_crossings``: car-steps with a car's centre beyond a wall (5 cm tolerance);
- ``energy_gaining_contacts``: contact resolutions that raised the touching cars' kinetic energy
  (the world's own audit, :attr:`World.energy_gaining_contacts`);
- ``over_speed``: car-steps faster than the fastest launch speed or the car's top speed
  (whichever is higher) by more than 15 % (slipstream and pushes stay within that).
"""

from __future__ import annotations

import numpy as np

from sophy.sim.car import CarParams
from sophy.sim.track import Track
from sophy.sim.world import World

WALL_TOLERANCE_M = 0.05


def fuzz(track: Track, car: CarParams, car_steps: int, seed: int = 0, n_worlds: int = 4, n_cars: int = 20,
         max_speed_mps: float = 100.0, relaunch_steps: int = 80) -> dict[str, float]:
    world = World(track, car, n_worlds, n_cars)
    rng = np.random.default_rng(seed)
    steps = max(1, -(-car_steps // (n_worlds * n_cars)))
    limit = 1.15 * max(max_speed_mps, car.top_speed_estimate_mps())
    out = {"car_steps": 0, "nan": 0, "wall_crossings": 0, "over_speed": 0, "contact_steps": 0}
    max_speed = 0.0
    steer = np.zeros((n_worlds, n_cars))
    for t in range(steps):
        if t % relaunch_steps == 0:
            shape = (n_worlds, n_cars)
            s = rng.uniform(0, track.length_m, (n_worlds, 1)) + rng.uniform(0, 60.0, shape)
            idx = (np.mod(s, track.length_m) / track.ds_m).astype(int) % track.n_points
            half = np.minimum(track.width_left[idx], track.width_right[idx]) - car.width_m / 2
            speed = rng.uniform(0.0, max_speed_mps, (n_worlds, 1)) * np.ones(shape)
            world.reset(np.ones(shape, bool), s, rng.uniform(-1, 1, shape) * half, speed, rng.normal(0, 0.05, shape))
        steer = np.clip(0.8 * steer + rng.normal(0, 0.3, steer.shape), -1, 1)
        pedal = np.where(rng.uniform(size=steer.shape) < 0.85, 1.0, rng.uniform(-1, 1, steer.shape))
        world.step(np.stack([steer, pedal], axis=-1))
        st = world.state
        finite = np.isfinite(st.x) & np.isfinite(st.y) & np.isfinite(st.vx) & np.isfinite(st.vy) & np.isfinite(st.yaw_rate)
        out["nan"] += int((~finite).sum())
        idx = world.track_index
        beyond = (world.lateral > track.wall_left[idx] + WALL_TOLERANCE_M) | (world.lateral < -track.wall_right[idx] - WALL_TOLERANCE_M)
        out["wall_crossings"] += int(beyond.sum())
        v = world.speed()
        out["over_speed"] += int((v > limit).sum())
        max_speed = max(max_speed, float(np.nanmax(v)))
        out["contact_steps"] += int(world.contact.any(axis=2).sum())
        out["car_steps"] += world.n
    out["energy_gaining_contacts"] = world.energy_gaining_contacts
    out["max_speed_mps"] = round(max_speed, 2)
    out["speed_limit_mps"] = round(limit, 2)
    return out

"""The built-in AI and the PID drivers: scripted drivers, batched over every car of a
:class:`~sophy.sim.world.World`, compiled.

Both emit actions in the agent's own action space, ``[worlds, cars, 2]`` of (steering,
throttle/brake) in [-1, 1], so any car can be handed between a driver and a policy.

- :class:`BuiltinAI` races the reference racing line at ``pace``, a fraction of its own limit
  profile: the reference speed profile with each sector's corner speed scaled by a factor it
  learned on its own laps (:mod:`.limits`). Its pace is the track's ``ai_pace`` by default (0.88:
  about 1.13x the reference lap; at 1.0 it laps within 1.5-3.5 % of the reference), with per-car
  skill noise. It is the teacher, the
  field and the bar, so it drives as a racer:

  - *its speed law* (:func:`~sophy.sim.ai.speed.speed_law`) follows the profile, not a point
    ahead of it: full throttle below it, braking at the profile's own deceleration (fed forward) from the
    profile's braking point, so it reaches each corner at the corner's speed, with a feedback of
    ACCEL_GAIN per m/s that never brakes harder than a car closing on the one ahead needs;
  - *its line* is the racing line with the line's own margins, a car's line bias only on the
    straights;
  - *its racecraft* (:mod:`.traffic`): it follows a slower car at a
    time gap, closes up in its slipstream before a straight and pulls out from there, commits
    to the pass until it is by (or gives it up before it has drawn alongside if the straight
    runs out), never steers into a car alongside and runs side by side on a straight, so a
    standing grid moves off together, two by two.
- :class:`PIDDriver` holds a target lateral offset (left, centre or right of the centre line)
  and a target speed, as the paper's slipstream-training opponents did.

Both steer with the same laws (:mod:`.steering`): pure pursuit of a
point a speed-scaled preview ahead, or tracking of a line known at the car's place, with yaw-rate
damping (on the yaw rate over the last step) and counter-steer in a slide, the front tyres
never past their peak slip. Each car's decision is its own, car by car in numba (the same
kernels' conventions as :mod:`sophy.sim.kernel`): it reads the other cars of its world but
nothing another car decided this step. ``NUMBA_DISABLE_JIT=1`` runs them as plain Python.

Modules: :mod:`.line` (the line and the skill), :mod:`.speed` (the speed law), :mod:`.steering`,
:mod:`.traffic` (the racecraft), :mod:`.driver` (the drivers themselves) and :mod:`.limits`
(the AI's learned limit).
"""

from pathlib import Path

from sophy.sim.jit_cache import drop_stale

# The drivers' kernels inline the other modules here and the simulator's: numba's cache of them
# must follow those files too.
_HERE = Path(__file__).resolve()
drop_stale(_HERE, [*_HERE.parent.glob("*.py"), _HERE.parents[1] / "kernel.py", _HERE.parents[1] / "car.py"])

from sophy.sim.ai import driver as _driver  # noqa: E402
from sophy.sim.ai import limits as _limits  # noqa: E402
from sophy.sim.ai.driver import BuiltinAI, PIDDriver  # noqa: E402

# The AI drives its own learned limit by default (limits.py says how it is learned).
_driver.default_speed = lambda track, car: _limits.ai_limit(track, car).speed

__all__ = ["BuiltinAI", "PIDDriver"]

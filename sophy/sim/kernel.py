"""The simulator's physics: one compiled, per-car source (numba, cached on disk).

``step_frames`` advances every world by one agent step (0.1 s) as ``FRAMES_PER_STEP`` physics
frames of ``FRAME_DT``. Per world, each frame runs each car's dynamics, parks inactive cars,
projects every car onto the centre line (relative heading included) and applies the walls; then
the world's car-car contacts; then each car's surface and its off-course and wall timers. Once
per step, before the frames: each car's slipstream and the contacts' broad phase. Worlds are
independent. ``NUMBA_DISABLE_JIT=1`` runs all of it as plain Python, for a debugger.

**The car** (one frame, :func:`_integrate_car`):

- *Chassis*: a planar rigid body (x, y, yaw) with body-frame velocities ``vx, vy`` and yaw rate
  ``r``. The axles' forces act on a single-track layout; each axle's force is the sum of its
  left and right tyre, so each tyre has its own load and slip angle.
- *Loads*: static split by the CG's place, aero downforce split by ``aero_front_share``, and
  quasi-static longitudinal (``m ax h / L``) and lateral (``m ay h / track``) load transfer from
  the last frame's filtered accelerations.
- *Tyres*: Pacejka's magic formula ``D sin(C atan(B x))`` per tyre, with a load-sensitive peak
  friction ``mu(Fz) = mu0 (1 - q (Fz/Fz0 - 1))`` and a surface grip factor (grass, run-off).
  Combined slip on a friction ellipse: the resultant of ``Fx`` and ``Fy`` stays within ``Fmax``;
  the lateral force gets what the transmitted ``Fx`` leaves.
- *Powertrain*: throttle ``u > 0`` asks for ``u * min(F_max, P / v)``; brake ``u < 0`` for
  ``|u| * F_brake`` with a fixed front share. Traction control and ABS cap each tyre's driven or
  braking force at ``aid_level`` times the grip its lateral force leaves, ``sqrt(Fmax^2 - Fy^2)``.
  Without aids the tyre saturates and its lateral grip collapses (a spin under full throttle).
- *Resistances*: aero drag (cut by slipstream), rolling resistance, gravity along the slope and,
  on banked road, across it.
- *Steering*: the wheel angle follows the command at a bounded rate.
- *Low speed*: below ``BLEND_LO`` the yaw rate and side slip blend into the kinematic bicycle
  model, which keeps the explicit integration stable where slip angles are ill-defined.
- *Slip ratio*: the model has no wheel-spin state, so the ratio is *estimated*: the slip at which
  the longitudinal magic formula gives the force the tyre transmits, ``kappa = tan(asin(Fx /
  Fx_max) / Cx) / Bx`` on the rising branch. A demand beyond the grip (possible only with the aids
  off) slides the tyre, reported past the peak, ``kappa_peak * (1 + 4 * excess)``, capped at 1.

**The world** (walls, contacts, slipstream): a car whose body crosses a wall is pushed back
``WALL_CLEARANCE_M`` clear of it, loses its speed into it (a small restitution) and has its speed
along it scrubbed. Car-car contacts: a broad phase once per step (pairs close in x, y *and* along
the track, so cars on a bridge and under it never touch), oriented-rectangle overlaps every
frame, then sequential rigid-body impulses that conserve momentum and add no energy, and the
contact part of each car. Slipstream: the drag cut is full up to ``SLIP_NEAR_M`` behind a car,
fading to 0 at ``SLIP_RANGE_M``, inside a cone that widens behind the leader; it scales with the
leader's speed, and only a car on the same stretch of track (not on a bridge above) gives it.

The kernels take their arrays as named tuples (:class:`CarConsts`, :class:`TrackArrays`,
:class:`CarArrays`, :class:`PairArrays`), built by name once by the world over its own arrays,
which are written in place. They never allocate, so they run without numba's reference counting
(``_nrt=False``): with it, every array read through the tuples in the frame loop paid an atomic
increment and decrement, and the loop ran about 3x slower. ``tests/reference_dynamics.py`` is the
slow, obvious single-car model the car is checked against; ``tests/test_trajectories.py`` holds
the whole step to trajectories recorded when a numpy twin of this file still existed.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from sophy.sim.car import AIR_DENSITY, GRAVITY

JIT = dict(cache=True, error_model="numpy", nogil=True, _nrt=False)

FRAME_DT = 1.0 / 60.0
FRAMES_PER_STEP = 6  # an agent step of the world
STEP_DT = FRAMES_PER_STEP * FRAME_DT  # 0.1 s
BLEND_LO = 3.0  # m/s: fully kinematic below
BLEND_HI = 8.0  # m/s: fully dynamic above
ACCEL_FILTER = 0.5  # first-order filter on the accelerations used for load transfer
MIN_LOAD_N = 0.0

WALL_RESTITUTION = 0.1
WALL_FRICTION = 0.4
WALL_SCRUB_PER_FRAME = 0.02
#: A car pushed out of a wall is left this far clear of it. Left exactly on the wall, a car
#: resting against it would touch it or not in the next frame on the last bit of its position.
WALL_CLEARANCE_M = 1e-3

#: The part of a car in a contact (``World.contact_kind``), from the contact normal in its body frame.
CONTACT_NONE, CONTACT_FRONT, CONTACT_REAR, CONTACT_SIDE = 0, 1, 2, 3
CONTACT_RESTITUTION = 0.2
CONTACT_MAX_ALONG_M = 40.0  # cars further apart than this along the centre line never touch
CONTACT_FRICTION = 0.3

SLIP_MAX_CUT = 0.35
SLIP_NEAR_M = 8.0
SLIP_RANGE_M = 35.0
SLIP_CONE_DEG = 6.0
SLIP_FULL_SPEED_MPS = 40.0
SLIP_CONE_TAN = math.tan(math.radians(SLIP_CONE_DEG))


#: One car class's constants, derived once from its :class:`~sophy.sim.car.CarParams` by
#: :func:`car_consts`: masses, lengths and loads (SI units), the tyres' shape factors, the
#: steering's limits (rad, rad a frame), the driver aids, and per tyre (fl, fr, rl, rr) the
#: wheel positions in the body frame (x forward, y left) and the drive and brake shares.
CarConsts = namedtuple("CarConsts", (
    "m a b L half_track static_front static_rear nominal_load k_drag k_down lat_b lat_c long_b long_c max_steer "
    "steer_step has_aid_drive aid_drive has_aid_brake aid_brake cg_height track_width aero_front_share "
    "roll_front_share tyre_mu load_sensitivity max_drive_force power max_brake_force rolling_resistance yaw_inertia "
    "long_peak_slip lat_peak_slip length half_len half_wid broad_r2 wheel_x wheel_y drive_share brake_share"))


#: The track, interleaved for the kernels' random access: ``xy[n_points, 2]`` for the nearest-point
#: search and one row ``props[i]`` of every other field (``TRACK_COLUMNS``, indexed by ``T_*``);
#: the lap's length, the kerb, the grass's grip, the search window (points) and whether it banks.
TrackArrays = namedtuple("TrackArrays", "xy props length_m kerb_m grass_grip window banked")
TRACK_COLUMNS = ("tan_x", "tan_y", "s", "heading", "curvature", "width_left", "width_right", "wall_left",
                 "wall_right", "slope", "bank", "section_id")
(T_TAN_X, T_TAN_Y, T_S, T_HEADING, T_CURV, T_WIDTH_L, T_WIDTH_R, T_WALL_L, T_WALL_R, T_SLOPE, T_BANK,
 T_SECTION) = range(len(TRACK_COLUMNS))


#: The per-car arrays (flat, ``worlds * cars``), which the world holds as ``World.state``: the car's
#: state (position, yaw, body-frame velocities in m/s with ``vx`` forward and ``vy`` left, the yaw
#: rate (+ counter-clockwise), the road-wheel angle (+ left), the filtered body-frame specific
#: force, each tyre's load (N), slip angle (rad) and estimated slip ratio, the pedals in [0, 1]);
#: then whether the car races, its place on the track, its surface, timers, heading relative to
#: the centre line, slipstream and unwrapped progress (m), which are the world's own attributes too.
CarArrays = namedtuple("CarArrays", (
    "x y yaw vx vy yaw_rate steer ax ay tyre_load slip_angle slip_ratio throttle brake active s lateral track_heading "
    "track_index section tyre_out surface_grip off_course off_course_time lap_off_course_time wall_contact "
    "wall_contact_frame wall_time rel_cos rel_sin slipstream distance_m step_yaw_rate"))
STATE_FIELDS = CarArrays._fields[:CarArrays._fields.index("active")]
_TYRE_FIELDS = ("tyre_load", "slip_angle", "slip_ratio", "tyre_out", "surface_grip")
_TYPES = dict(active=bool, track_index=np.int64, section=np.int64, tyre_out=bool, off_course=bool, wall_contact=bool,
              wall_contact_frame=bool)


def car_arrays(n: int) -> CarArrays:
    """The arrays of ``n`` cars at rest: zeros, but the full grip of tarmac and a heading along
    the centre line (tyre fields ``[n, 4]``, tyre order fl, fr, rl, rr)."""
    ones = ("surface_grip", "rel_cos")
    return CarArrays(**{f: np.full((n, 4) if f in _TYRE_FIELDS else n, 1 if f in ones else 0, _TYPES.get(f, np.float64))
                        for f in CarArrays._fields})


#: Per-world pair state: the contact flags ``contact[w, c, c]`` and parts ``contact_kind`` (int8),
#: ``ghost[w]``, the step's broad-phase candidates (``cand_n[w]``, ``cand_i``/``cand_j[w, pairs]``),
#: and one world's frame of contacts: ``hit_f[pairs, 5]`` (nx, ny, depth, dx, dy), ``hit_ij[pairs,
#: 2]`` (the in-world cars), ``touched[c]`` (whether each car is in this frame's impulses),
#: ``vel[c, 5]`` (world vx, vy, yaw rate, cos and sin of yaw), ``axes[4, 2]`` (one pair's
#: separating axes) and ``tyres[3, 4]`` (one car's tyre loads and forces).
PairArrays = namedtuple("PairArrays", "contact contact_kind ghost cand_n cand_i cand_j hit_f hit_ij touched vel axes tyres")


def car_consts(car) -> CarConsts:
    """The kernels' constants of one car class, each by name."""
    c = car
    a, b, L, m = c.cg_to_front_m, c.cg_to_rear_m, c.wheelbase_m, c.mass_kg
    half_track = c.track_width_m / 2
    shares = lambda front: np.array([front / 2] * 2 + [(1 - front) / 2] * 2)  # noqa: E731
    return CarConsts(
        m=m, a=a, b=b, L=L, half_track=half_track, static_front=m * GRAVITY * b / L, static_rear=m * GRAVITY * a / L,
        nominal_load=m * GRAVITY / 4, k_drag=0.5 * AIR_DENSITY * c.drag_area_m2, k_down=0.5 * AIR_DENSITY * c.lift_area_m2,
        lat_b=c.lat_b, lat_c=c.lat_shape_c, long_b=c.long_b, long_c=c.long_shape_c, max_steer=c.max_steer_rad,
        steer_step=np.deg2rad(c.steer_rate_deg_s) * FRAME_DT,
        has_aid_drive=bool(c.traction_control), aid_drive=float(c.aid_level if c.traction_control else 0.0),
        has_aid_brake=bool(c.abs), aid_brake=float(c.aid_level if c.abs else 0.0),
        cg_height=c.cg_height_m, track_width=c.track_width_m, aero_front_share=c.aero_front_share,
        roll_front_share=c.roll_front_share, tyre_mu=c.tyre_mu, load_sensitivity=c.tyre_load_sensitivity,
        max_drive_force=c.max_drive_force_n, power=c.power_w, max_brake_force=c.max_brake_force_n,
        rolling_resistance=c.rolling_resistance, yaw_inertia=c.yaw_inertia_kgm2,
        long_peak_slip=c.long_peak_slip_ratio, lat_peak_slip=math.radians(c.lat_peak_slip_deg),
        length=c.length_m, half_len=c.length_m / 2, half_wid=c.width_m / 2,
        broad_r2=(c.length_m**2 + c.width_m**2) * 1.05,
        wheel_x=np.array([a, a, -b, -b]), wheel_y=np.array([half_track, -half_track, half_track, -half_track]),
        drive_share=shares(c.drive_front_share), brake_share=shares(c.brake_front_share),
    )


def track_arrays(track, banked: bool) -> TrackArrays:
    fields = {"tan_x": track.tangent[:, 0], "tan_y": track.tangent[:, 1], "section_id": track.section_id}
    props = np.column_stack([fields.get(name, getattr(track, name, None)) for name in TRACK_COLUMNS]).astype(np.float64)
    return TrackArrays(
        xy=np.ascontiguousarray(np.column_stack([track.x, track.y])), props=np.ascontiguousarray(props),
        length_m=float(track.length_m), kerb_m=float(track.kerb_m), grass_grip=float(track.grass_grip),
        window=int(track.search_window), banked=bool(banked),
    )


def pair_arrays(n_worlds: int, n_cars: int, contact: np.ndarray, contact_kind: np.ndarray,
                ghost: np.ndarray) -> PairArrays:
    pairs = max(1, n_cars * (n_cars - 1) // 2)
    return PairArrays(
        contact=contact, contact_kind=contact_kind, ghost=ghost, cand_n=np.zeros(n_worlds, np.int64),
        cand_i=np.zeros((n_worlds, pairs), np.int64), cand_j=np.zeros((n_worlds, pairs), np.int64),
        hit_f=np.zeros((pairs, 5)), hit_ij=np.zeros((pairs, 2), np.int64), touched=np.full(n_cars, -1, np.int64),
        vel=np.zeros((n_cars, 5)), axes=np.zeros((4, 2)), tyres=np.zeros((3, 4)),
    )


# ---------------------------------------------------------------------- the car's frame
@njit(inline="always", _nrt=False)
def clamp(v, lo, hi):
    """``v`` within ``[lo, hi]`` (``np.clip``'s order: the lower bound first)."""
    return min(max(v, lo), hi)


@njit(inline="always", _nrt=False)
def _sign(v):
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(inline="always", _nrt=False)
def _mod(x, length):
    """``x % length`` for ``x`` in ``[-length, 2 length)``, as Python and numpy round it, without
    the library call."""
    if x < 0.0:
        return x + length
    if x >= length:
        return x - length
    return x


@njit(inline="always", _nrt=False)
def wrap(x, length):
    """``x % length`` as Python and numpy round it, without the library call for ``x`` in
    ``[-length, 2 length)`` (where the remainder is exact either way)."""
    if -length <= x < 2 * length:
        return _mod(x, length)
    return x % length


@njit(inline="always", _nrt=False)
def along_gap(s_a, s_b, length):
    """How far ``s_a`` is ahead of ``s_b`` along the lap, the shorter way (signed; arc lengths or
    unwrapped distances): the one along-lap gap of the kernels, the drivers and the env's kernels
    (``Track.along_gap`` is its array form)."""
    return wrap(s_a - s_b + length / 2, length) - length / 2


@njit(inline="always", _nrt=False)
def _along_apart(s_a, s_b, length):
    """Distance along the lap between two arc lengths in ``[0, length)`` (the shorter way)."""
    return abs(along_gap(s_a, s_b, length))


@njit(inline="always", _nrt=False)
def interp_at(field, s, length, ds, angle=False):
    """Periodic linear interpolation of a per-point field (points ``ds`` apart on a lap of
    ``length``) at arc length ``s``; an ``angle`` field is interpolated across the +-pi seam."""
    u = wrap(s, length) / ds  # >= 0: the floor is the integer part
    i0 = int(u)
    w = u - i0
    n = field.shape[0]
    i0 = i0 - n if i0 >= n else i0
    i1 = 0 if i0 + 1 == n else i0 + 1
    if angle:
        return field[i0] + w * ((field[i1] - field[i0] + math.pi) % (2 * math.pi) - math.pi)
    return field[i0] * (1.0 - w) + field[i1] * w


@njit(**JIT)
def interp_many(field, s, length, ds, angle, out):
    """:func:`interp_at` at every arc length of ``s`` (flat) into ``out``."""
    for k in range(s.shape[0]):
        out[k] = interp_at(field, s[k], length, ds, angle)


@njit(inline="always", **JIT)
def peak_friction(ck, load):
    """The load-sensitive peak friction coefficient of a tyre under ``load`` (N), before the
    surface's grip: the one friction law of the car and of the built-in AI's grip estimates."""
    mu = ck.tyre_mu * (1.0 - ck.load_sensitivity * (load / ck.nominal_load - 1.0))
    return max(mu, 0.3 * ck.tyre_mu)


@njit(inline="always", **JIT)
def resistance(ck, speed, drag_scale):
    """Aerodynamic drag (cut by ``drag_scale``) plus rolling resistance, which grows with the
    downforce (N)."""
    return ck.k_drag * drag_scale * speed**2 + ck.rolling_resistance * (ck.m * GRAVITY + ck.k_down * speed**2)


@njit(inline="always", **JIT)
def _tyre_loads(k, st, ck, speed, load):
    """Per-tyre loads of car ``k`` into ``load[4]``, tyre order fl, fr, rl, rr."""
    down = ck.k_down * speed**2
    long_shift = ck.m * st.ax[k] * ck.cg_height / ck.L  # + moves load to the rear
    lat_shift = ck.m * st.ay[k] * ck.cg_height / ck.track_width  # + (a left turn) loads the right
    front = 0.5 * (ck.static_front + down * ck.aero_front_share - long_shift)
    rear = 0.5 * (ck.static_rear + down * (1 - ck.aero_front_share) + long_shift)
    lf = lat_shift * ck.roll_front_share
    lr = lat_shift * (1 - ck.roll_front_share)
    load[0] = max(front - lf, MIN_LOAD_N)
    load[1] = max(front + lf, MIN_LOAD_N)
    load[2] = max(rear - lr, MIN_LOAD_N)
    load[3] = max(rear + lr, MIN_LOAD_N)
    for t in range(4):
        st.tyre_load[k, t] = load[t]


@njit(inline="always", **JIT)
def _tyre_forces(k, st, ck, delta, throttle, brake, load, fx, fy, report):
    """Slip angles, then each tyre's longitudinal and lateral force into ``fx``/``fy``
    (the magic formula, the aids and the friction ellipse)."""
    vx, vy, r = st.vx[k], st.vy[k], st.yaw_rate[k]
    drive = throttle * min(ck.max_drive_force, ck.power / max(vx, 1.0))
    # Brakes act only while rolling forward; a stopped car is held by the clamp vx >= 0.
    brake_f = brake * ck.max_brake_force * (1.0 if vx > 0.05 else 0.0)
    for t in range(4):
        fmax = peak_friction(ck, load[t]) * st.surface_grip[k, t] * load[t]
        # The slip angle from the velocity of the wheel's contact patch.
        wvx = vx - r * ck.wheel_y[t]
        wvy = vy + r * ck.wheel_x[t]
        alpha = (delta if t < 2 else 0.0) - math.atan2(wvy, max(abs(wvx), 1.0))
        st.slip_angle[k, t] = alpha
        fy0 = fmax * math.sin(ck.lat_c * math.atan(ck.lat_b * alpha))
        demand = drive * ck.drive_share[t] - brake_f * ck.brake_share[t]
        safe_fmax = max(fmax, 1e-6)
        # The grip the lateral force leaves (the friction ellipse, normalised to a circle).
        spare = math.sqrt(max(fmax * fmax - fy0 * fy0, 0.0))
        if demand >= 0:
            cap = spare * ck.aid_drive if ck.has_aid_drive else fmax
            aided = ck.has_aid_drive
        else:
            cap = spare * ck.aid_brake if ck.has_aid_brake else fmax
            aided = ck.has_aid_brake
        f_x = clamp(demand, -cap, cap)
        if report:
            use = abs(f_x) / safe_fmax
            # Only an unaided tyre can be asked for more than its grip: it then spins or locks.
            excess = 0.0 if aided else max(abs(demand) / safe_fmax - 1.0, 0.0)
            kappa = math.tan(math.asin(min(use, 1.0)) / ck.long_c) / ck.long_b
            if excess > 0:
                kappa = ck.long_peak_slip * (1 + 4 * excess)
            st.slip_ratio[k, t] = _sign(f_x) * min(kappa, 1.0)
        # The friction ellipse: the lateral force gets what the transmitted Fx leaves of the grip.
        lat_cap = math.sqrt(max(fmax * fmax - f_x * f_x, 0.0))
        fx[t] = f_x
        fy[t] = clamp(fy0, -lat_cap, lat_cap)


@njit(inline="always", **JIT)
def _integrate_car(k, st, ck, steer_cmd, pedal_cmd, drag_scale, slope, bank, banked, report, scratch):
    """Advance car ``k`` by one frame. Commands are in [-1, 1]; ``slope`` is the road's grade
    along the car and ``bank`` its bank angle across it (rad, > 0 raises the car's right side,
    whose gravity pushes the car left). ``report`` asks for the slip-ratio estimate (an output
    only, skipped in the frames of a step whose state nobody observes)."""
    dt = FRAME_DT
    # The steering follows its command at a bounded rate.
    target = clamp(steer_cmd, -1.0, 1.0) * ck.max_steer
    st.steer[k] += clamp(target - st.steer[k], -ck.steer_step, ck.steer_step)
    delta = st.steer[k]
    pedal = clamp(pedal_cmd, -1.0, 1.0)
    throttle = max(pedal, 0.0)
    brake = max(-pedal, 0.0)
    st.throttle[k] = throttle
    st.brake[k] = brake
    vx, vy, r = st.vx[k], st.vy[k], st.yaw_rate[k]
    speed = math.hypot(vx, vy)
    load, fx, fy = scratch[0], scratch[1], scratch[2]
    _tyre_loads(k, st, ck, speed, load)
    _tyre_forces(k, st, ck, delta, throttle, brake, load, fx, fy, report)
    fxf, fyf = fx[0] + fx[1], fy[0] + fy[1]
    fxr, fyr = fx[2] + fx[3], fy[2] + fy[3]
    cos_d, sin_d = math.cos(delta), math.sin(delta)
    resist = resistance(ck, speed, drag_scale) * (1.0 if vx > 0.01 else 0.0)
    grade = ck.m * GRAVITY * slope / math.sqrt(1.0 + slope**2)
    force_x = fxf * cos_d - fyf * sin_d + fxr - resist - grade
    force_y = fxf * sin_d + fyf * cos_d + fyr
    if banked:
        force_y = force_y + ck.m * GRAVITY * math.sin(bank)
    yaw_moment = ck.a * (fxf * sin_d + fyf * cos_d) - ck.b * fyr
    yaw_moment += ck.half_track * ((fx[1] + fx[3]) - (fx[0] + fx[2]))
    ax_spec = force_x / ck.m
    ay_spec = force_y / ck.m
    # The body frame turns by r*dt: rotate the velocity exactly (explicit Euler on the vy*r,
    # -vx*r terms would grow |v| by sqrt(1 + (r dt)^2) a frame, energy from nowhere in a spin),
    # then add the forces. No reverse gear: vx >= 0.
    cos_r, sin_r = math.cos(r * dt), math.sin(r * dt)
    vx_new = max(vx * cos_r - vy * -sin_r + ax_spec * dt, 0.0)
    vy_new = vx * -sin_r + vy * cos_r + ay_spec * dt
    r_new = r + yaw_moment / ck.yaw_inertia * dt
    # The low-speed blend into the kinematic bicycle model.
    w = clamp((speed - BLEND_LO) / (BLEND_HI - BLEND_LO), 0.0, 1.0)
    r_kin = vx_new * math.tan(delta) / ck.L
    st.yaw_rate[k] = w * r_new + (1 - w) * r_kin
    st.vy[k] = w * vy_new + (1 - w) * (r_kin * ck.b)
    st.vx[k] = vx_new
    cos_y, sin_y = math.cos(st.yaw[k]), math.sin(st.yaw[k])
    st.x[k] += (st.vx[k] * cos_y - st.vy[k] * sin_y) * dt
    st.y[k] += (st.vx[k] * sin_y + st.vy[k] * cos_y) * dt
    st.yaw[k] += st.yaw_rate[k] * dt
    st.ax[k] += ACCEL_FILTER * (ax_spec - st.ax[k])
    st.ay[k] += ACCEL_FILTER * (ay_spec - st.ay[k])


# ---------------------------------------------------------------------- track, walls, surface
@njit(inline="always", **JIT)
def _nearest_point(tr, px, py, hint):
    """The nearest centre-line point: a window of ``±window`` points around ``hint`` (the last
    nearest index), else, when the best match lies on the window's edge or far from the centre
    line, the whole line (the first minimum on ties)."""
    n = tr.xy.shape[0]
    best, arg, at = np.inf, 0, 0
    first = hint - tr.window
    for o in range(2 * tr.window + 1):
        c = first + o
        if c < 0:
            c += n
        elif c >= n:
            c -= n
        d2 = (tr.xy[c, 0] - px) ** 2 + (tr.xy[c, 1] - py) ** 2
        if d2 < best:
            best, arg, at = d2, c, o
    if at == 0 or at == 2 * tr.window or best > (tr.props[arg, T_WALL_L] + tr.props[arg, T_WALL_R] + 20.0) ** 2:
        return _global_nearest(tr, px, py)
    return arg


@njit(**JIT)
def _global_nearest(tr, px, py):
    best, arg = np.inf, 0
    for c in range(tr.xy.shape[0]):
        d2 = (px - tr.xy[c, 0]) ** 2 + (py - tr.xy[c, 1]) ** 2
        if d2 < best:
            best, arg = d2, c
    return arg


@njit(inline="always", **JIT)
def _project_car(k, st, tr):
    """Arc length, lateral offset, heading and index of car ``k``, and its relative heading."""
    idx = _nearest_point(tr, st.x[k], st.y[k], st.track_index[k])
    row = tr.props[idx]
    dx, dy = st.x[k] - tr.xy[idx, 0], st.y[k] - tr.xy[idx, 1]
    tx, ty = row[T_TAN_X], row[T_TAN_Y]
    along = dx * tx + dy * ty
    lat = -dx * ty + dy * tx
    # The curvature correction: on an arc, the along-track offset at lateral n maps to
    # ``along / (1 - kappa n)`` of centre-line arc length.
    denom = max(1.0 - row[T_CURV] * lat, 0.2)
    st.s[k] = _mod(row[T_S] + along / denom, tr.length_m)
    st.lateral[k] = lat
    st.track_heading[k] = row[T_HEADING] + row[T_CURV] * along / denom
    st.track_index[k] = idx
    st.section[k] = int(row[T_SECTION])
    rel = st.yaw[k] - st.track_heading[k]
    st.rel_cos[k] = math.cos(rel)
    st.rel_sin[k] = math.sin(rel)


@njit(inline="always", **JIT)
def _wall_car(k, st, tr, ck):
    """Push car ``k`` out of a wall, take its speed into it and scrub its speed along it."""
    extent = ck.half_wid * abs(st.rel_cos[k]) + ck.half_len * abs(st.rel_sin[k])
    idx = st.track_index[k]
    pen_left = st.lateral[k] + extent - tr.props[idx, T_WALL_L]
    pen_right = -st.lateral[k] + extent - tr.props[idx, T_WALL_R]
    hit = (pen_left > 0 or pen_right > 0) and st.active[k]
    st.wall_contact_frame[k] = hit
    if not hit:
        return
    st.wall_contact[k] = True
    side = 1.0 if pen_left > 0 else -1.0  # +1: the left wall
    push = -side * (max(pen_left if side > 0 else pen_right, 0.0) + WALL_CLEARANCE_M)
    nx, ny = -math.sin(st.track_heading[k]), math.cos(st.track_heading[k])  # the centre line's left normal
    st.x[k] += push * nx
    st.y[k] += push * ny
    st.lateral[k] += push
    cy, sy = math.cos(st.yaw[k]), math.sin(st.yaw[k])
    vwx = st.vx[k] * cy - st.vy[k] * sy
    vwy = st.vx[k] * sy + st.vy[k] * cy
    # The world velocity: remove its part into the wall, then scrub the part along it.
    into = max((vwx * nx + vwy * ny) * side, 0.0)
    vwx -= side * (1 + WALL_RESTITUTION) * into * nx
    vwy -= side * (1 + WALL_RESTITUTION) * into * ny
    tx, ty = ny, -nx
    vt = vwx * tx + vwy * ty
    vt_new = _sign(vt) * max(abs(vt) * (1 - WALL_SCRUB_PER_FRAME) - WALL_FRICTION * into, 0.0)
    vwx += (vt_new - vt) * tx
    vwy += (vt_new - vt) * ty
    st.vx[k] = max(vwx * cy + vwy * sy, 0.0)
    st.vy[k] = -vwx * sy + vwy * cy
    st.yaw_rate[k] *= 0.7


@njit(inline="always", **JIT)
def _tyres_out(k, st, tr, ck):
    """Tyres off the tarmac and kerb, the off-course flag and the surface grip of car ``k``."""
    idx = st.track_index[k]
    left, right = tr.props[idx, T_WIDTH_L] + tr.kerb_m, -(tr.props[idx, T_WIDTH_R] + tr.kerb_m)
    out = 0
    for t in range(4):
        tl = st.lateral[k] + (ck.wheel_x[t] * st.rel_sin[k] + ck.wheel_y[t] * st.rel_cos[k])
        o = tl > left or tl < right
        st.tyre_out[k, t] = o
        st.surface_grip[k, t] = tr.grass_grip if o else 1.0
        out += o
    st.off_course[k] = out >= 3 and st.active[k]


@njit(inline="always", **JIT)
def _surface_car(k, st, tr, ck):
    """Car ``k``'s surface after a frame, and its off-course and wall timers."""
    _tyres_out(k, st, tr, ck)
    if st.off_course[k]:
        st.off_course_time[k] += FRAME_DT
        st.lap_off_course_time[k] += FRAME_DT
    if st.wall_contact_frame[k]:
        st.wall_time[k] += FRAME_DT


@njit(**JIT)
def place(st, tr, ck, cars):
    """Project the just-launched ``cars`` (flat indices) onto the track and set their surfaces."""
    for k in cars:
        _project_car(k, st, tr)
        _tyres_out(k, st, tr, ck)


@njit(**JIT)
def integrate_loose(st, ck, steer, pedal, drag_scale, slope, frames, scratch):
    """``frames`` frames of the cars of ``st`` on a plane off any track (the dynamics' tests, a
    car's top speed), on the grip of ``st.surface_grip``; the slip ratio is reported in the last
    frame. ``scratch`` is ``[3, 4]``."""
    for frame in range(frames):
        for k in range(st.x.shape[0]):
            _integrate_car(k, st, ck, steer[k], pedal[k], drag_scale[k], slope[k], 0.0, False, frame == frames - 1,
                           scratch)


# ---------------------------------------------------------------------- cars against cars
@njit(**JIT)
def broad_phase(st, pr, ck, n_cars, length_m):
    """The pairs of each world that may touch during the coming step (once per step): those
    within the contact radius plus the distance the two can close in one step (their speeds,
    with a 50 % and 1 m margin for impulses), and near along the lap, since cars far apart along
    it are on different levels of a crossover (a bridge over the track), however close in x, y."""
    reach0 = math.sqrt(ck.broad_r2)
    for w in range(pr.cand_n.shape[0]):
        n = 0
        if not pr.ghost[w]:
            for i in range(n_cars):
                gi = w * n_cars + i
                if not st.active[gi]:
                    continue
                vi = math.hypot(st.vx[gi], st.vy[gi])
                for j in range(i + 1, n_cars):
                    gj = w * n_cars + j
                    if not st.active[gj]:
                        continue
                    dx, dy = st.x[gj] - st.x[gi], st.y[gj] - st.y[gi]
                    reach = reach0 + 1.5 * STEP_DT * (vi + math.hypot(st.vx[gj], st.vy[gj])) + 1.0
                    along = _along_apart(st.s[gj], st.s[gi], length_m)
                    if dx * dx + dy * dy < reach * reach and along < CONTACT_MAX_ALONG_M:
                        pr.cand_i[w, n] = i
                        pr.cand_j[w, n] = j
                        n += 1
        pr.cand_n[w] = n


@njit(**JIT)
def _radius(cy, sy, a0, a1, hl, hw):
    """Half the extent of a car (yaw cosine ``cy``, sine ``sy``) along the axis ``(a0, a1)``."""
    return hl * abs(a0 * cy + a1 * sy) + hw * abs(a0 * -sy + a1 * cy)


@njit(**JIT)
def _narrow_phase(w, st, pr, ck, n_cars):
    """Oriented-rectangle overlaps of world ``w``'s candidates, into ``pr.hit_*``; their count."""
    hits = 0
    axes = pr.axes
    for q in range(pr.cand_n[w]):
        i, j = pr.cand_i[w, q], pr.cand_j[w, q]
        gi, gj = w * n_cars + i, w * n_cars + j
        dxk, dyk = st.x[gj] - st.x[gi], st.y[gj] - st.y[gi]
        if not dxk * dxk + dyk * dyk < ck.broad_r2:
            continue
        ci, si, cj, sj = math.cos(st.yaw[gi]), math.sin(st.yaw[gi]), math.cos(st.yaw[gj]), math.sin(st.yaw[gj])
        axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1] = ci, si, -si, ci
        axes[2, 0], axes[2, 1], axes[3, 0], axes[3, 1] = cj, sj, -sj, cj
        best, depth = -1, np.inf
        for a in range(4):
            a0, a1 = axes[a, 0], axes[a, 1]
            overlap = (_radius(ci, si, a0, a1, ck.half_len, ck.half_wid) + _radius(cj, sj, a0, a1, ck.half_len, ck.half_wid)
                       - abs(a0 * dxk + a1 * dyk))
            if overlap <= 0:
                best = -1
                break
            if overlap < depth:
                best, depth = a, overlap
        if best < 0:
            continue
        flip = -1.0 if axes[best, 0] * dxk + axes[best, 1] * dyk < 0 else 1.0
        pr.hit_f[hits, 0], pr.hit_f[hits, 1] = axes[best, 0] * flip, axes[best, 1] * flip
        pr.hit_f[hits, 2], pr.hit_f[hits, 3], pr.hit_f[hits, 4] = depth, dxk, dyk
        pr.hit_ij[hits, 0], pr.hit_ij[hits, 1] = i, j
        hits += 1
    return hits


@njit(**JIT)
def _kind(bx, by):
    if abs(bx) >= abs(by):
        return CONTACT_FRONT if bx > 0 else CONTACT_REAR
    return CONTACT_SIDE


@njit(**JIT)
def _contacts_world(w, st, pr, ck, n_cars):
    """Separate world ``w``'s overlapping pairs (each car half the depth plus a 1 cm slop), exchange
    their impulses one contact after another (a car may touch several in a frame) and flag them.
    The velocities go back to the body frame with the forward speed floored at 0, which only
    removes energy. Returns 1 if the impulses raised the energy: an audit kept for the fuzz
    checks (``World.energy_gaining_contacts``)."""
    hits = _narrow_phase(w, st, pr, ck, n_cars)
    if hits == 0:
        return 0
    base = w * n_cars
    for h in range(hits):
        gi, gj = base + pr.hit_ij[h, 0], base + pr.hit_ij[h, 1]
        nx, ny, corr = pr.hit_f[h, 0], pr.hit_f[h, 1], 0.5 * pr.hit_f[h, 2] + 0.01
        st.x[gi] += -corr * nx
        st.y[gi] += -corr * ny
        st.x[gj] += corr * nx
        st.y[gj] += corr * ny
    pr.touched[:] = -1
    for h in range(hits):
        pr.touched[pr.hit_ij[h, 0]] = 1
        pr.touched[pr.hit_ij[h, 1]] = 1
    before = 0.0
    for c in range(n_cars):
        if pr.touched[c] > 0:
            g = base + c
            cy, sy = math.cos(st.yaw[g]), math.sin(st.yaw[g])
            pr.vel[c, 0] = st.vx[g] * cy - st.vy[g] * sy
            pr.vel[c, 1] = st.vx[g] * sy + st.vy[g] * cy
            pr.vel[c, 2], pr.vel[c, 3], pr.vel[c, 4] = st.yaw_rate[g], cy, sy
            before += _energy(st.vx[g], st.vy[g], st.yaw_rate[g], ck)
    for h in range(hits):
        i, j = pr.hit_ij[h, 0], pr.hit_ij[h, 1]
        nx, ny = pr.hit_f[h, 0], pr.hit_f[h, 1]
        _impulse(pr.vel, i, j, nx, ny, pr.hit_f[h, 3] / 2, pr.hit_f[h, 4] / 2, ck)
        ci, si, cj, sj = pr.vel[i, 3], pr.vel[i, 4], pr.vel[j, 3], pr.vel[j, 4]
        pr.contact[w, i, j] = True
        pr.contact[w, j, i] = True
        pr.contact_kind[w, i, j] = _kind(nx * ci - ny * -si, nx * -si + ny * ci)
        pr.contact_kind[w, j, i] = _kind(-nx * cj - -ny * -sj, -nx * -sj + -ny * cj)
    after = 0.0
    for c in range(n_cars):
        if pr.touched[c] > 0:
            g = base + c
            vwx, vwy, cy, sy = pr.vel[c, 0], pr.vel[c, 1], pr.vel[c, 3], pr.vel[c, 4]
            st.vx[g] = max(vwx * cy - vwy * -sy, 0.0)
            st.vy[g] = vwx * -sy + vwy * cy
            st.yaw_rate[g] = pr.vel[c, 2]
            after += _energy(st.vx[g], st.vy[g], st.yaw_rate[g], ck)
    return 1 if after > before * (1 + 1e-9) + 1e-6 else 0


@njit(**JIT)
def _energy(vx, vy, r, ck):
    return 0.5 * ck.m * (vx**2 + vy**2) + 0.5 * ck.yaw_inertia * r**2


@njit(**JIT)
def _impulse(vel, a, b, n_x, n_y, r_x, r_y, ck):
    """The normal then the friction impulse between cars ``a`` and ``b`` (world-frame ``vel``
    rows: vx, vy, yaw rate). ``n`` is the contact normal from a to b, and the contact point sits
    at ``+r`` from a's centre (``-r`` from b's). The normal impulse leaves the closing speed at
    the point times ``-CONTACT_RESTITUTION``; the friction impulse at most stops the sliding
    there, capped at ``CONTACT_FRICTION`` times the normal one. Each uses the current velocities
    and the pair's effective mass (mass and yaw inertia): momentum is conserved and no impulse
    adds kinetic energy."""
    inv_m = 1.0 / ck.m
    inv_i = 1.0 / ck.yaw_inertia
    normal = 0.0
    for phase in range(2):
        d_x, d_y = (n_x, n_y) if phase == 0 else (-n_y, n_x)
        # b's point against a's along d; the arm is r x d (b's is -r x d).
        rel = ((vel[b, 0] + vel[b, 2] * r_y - vel[a, 0] + vel[a, 2] * r_y) * d_x
               + (vel[b, 1] - vel[b, 2] * r_x - vel[a, 1] - vel[a, 2] * r_x) * d_y)
        arm = r_x * d_y - r_y * d_x
        k = 2.0 * inv_m + 2.0 * arm * arm * inv_i
        if phase == 0:
            if rel >= 0.0:
                return  # parting already: no impulse, no friction
            lam = -(1.0 + CONTACT_RESTITUTION) * rel / k
            normal = lam
        else:
            lam = min(max(-rel / k, -CONTACT_FRICTION * normal), CONTACT_FRICTION * normal)
        vel[b, 0] += lam * d_x * inv_m
        vel[b, 1] += lam * d_y * inv_m
        vel[b, 2] -= lam * arm * inv_i
        vel[a, 0] -= lam * d_x * inv_m
        vel[a, 1] -= lam * d_y * inv_m
        vel[a, 2] -= lam * arm * inv_i


# ---------------------------------------------------------------------- the step
@njit(**JIT)
def slipstream(st, pr, ck, n_cars, length_m):
    """Each car's drag cut from the cars ahead of it, capped at ``SLIP_MAX_CUT``."""
    lead = pr.vel  # per car of the world: the speed factor, cos and sin of the yaw
    for w in range(pr.ghost.shape[0]):
        base = w * n_cars
        for j in range(n_cars):
            g = base + j
            lead[j, 0] = clamp(math.hypot(st.vx[g], st.vy[g]) / SLIP_FULL_SPEED_MPS, 0.0, 1.0) ** 2
            lead[j, 3], lead[j, 4] = math.cos(st.yaw[g]), math.sin(st.yaw[g])
        for i in range(n_cars):
            gi = base + i
            cut = 0.0
            if n_cars > 1 and not pr.ghost[w] and st.active[gi]:
                for j in range(n_cars):
                    gj = base + j
                    if j == i or not st.active[gj]:
                        continue
                    cut += _slip_cut(st, ck, gi, gj, lead[j, 0], lead[j, 3], lead[j, 4], length_m)
            st.slipstream[gi] = min(cut, SLIP_MAX_CUT)


@njit(inline="always", **JIT)
def _slip_cut(st, ck, gi, gj, fast, c, s, length_m):
    """The drag cut that leader ``gj`` gives follower ``gi``."""
    dx, dy = st.x[gi] - st.x[gj], st.y[gi] - st.y[gj]
    behind = -(dx * c - dy * -s) - ck.length
    if not behind > -ck.length * 0.5:
        return 0.0
    ds = _along_apart(st.s[gi], st.s[gj], length_m)  # not a car on a bridge above
    if not ds < CONTACT_MAX_ALONG_M + SLIP_RANGE_M:
        return 0.0
    side = dx * -s + dy * c
    cone = ck.half_wid + 0.5 + max(behind, 0.0) * SLIP_CONE_TAN
    depth = clamp((SLIP_RANGE_M - behind) / (SLIP_RANGE_M - SLIP_NEAR_M), 0.0, 1.0)
    width = clamp(1.0 - abs(side) / cone, 0.0, 1.0)
    return SLIP_MAX_CUT * depth * width * fast


@njit(**JIT)
def step_frames(st, tr, ck, pr, n_cars, actions, held, hold):
    """One agent step of every world, from its slipstream and broad phase to its surfaces (one
    call, so one dispatch; the world times the laps). ``actions``/``held`` are
    ``[n, 2]``; car k drives ``held`` for its first ``hold[k]`` frames. Returns the number of
    contact resolutions that raised the energy."""
    slipstream(st, pr, ck, n_cars, tr.length_m)
    if n_cars > 1:
        broad_phase(st, pr, ck, n_cars, tr.length_m)
    n_worlds = pr.ghost.shape[0]
    scratch = pr.tyres
    gained = 0
    for w in range(n_worlds):
        base = w * n_cars
        for frame in range(FRAMES_PER_STEP):
            report = frame == FRAMES_PER_STEP - 1
            for c in range(n_cars):
                k = base + c
                a = held if frame < hold[k] else actions
                drag_scale = 1.0 - st.slipstream[k]
                slope = tr.props[st.track_index[k], T_SLOPE] * st.rel_cos[k]
                bank = tr.props[st.track_index[k], T_BANK] * st.rel_cos[k]
                _integrate_car(k, st, ck, a[k, 0], a[k, 1], drag_scale, slope, bank, tr.banked, report, scratch)
                if not st.active[k]:
                    st.vx[k] = 0.0
                    st.vy[k] = 0.0
                    st.yaw_rate[k] = 0.0
                _project_car(k, st, tr)
                _wall_car(k, st, tr, ck)
            if n_cars > 1:
                gained += _contacts_world(w, st, pr, ck, n_cars)
            for c in range(n_cars):
                _surface_car(base + c, st, tr, ck)
    return gained

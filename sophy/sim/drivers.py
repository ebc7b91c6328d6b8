"""Scripted drivers, batched over every car of a :class:`~sophy.sim.world.World`, compiled.

Both emit actions in the agent's own action space, ``[worlds, cars, 2]`` of (steering,
throttle/brake) in [-1, 1], so any car can be handed between a driver and a policy.

- :class:`BuiltinAI` races the reference racing line at ``pace``, a fraction of the reference
  speed profile (the track's ``ai_pace`` by default, 0.88: about 1.13x the reference lap; at
  1.0 it laps within 2-4 % of the reference), with per-car skill noise. It is the teacher, the
  field and the bar, so it drives as a racer:

  - *its speed law* (:func:`_speed_law`) follows the profile, not a point ahead of it: full
    throttle below it, braking at the profile's own deceleration (fed forward) from the
    profile's braking point, so it reaches each corner at the corner's speed, with a feedback of
    ACCEL_GAIN per m/s that never brakes harder than a car closing on the one ahead needs;
  - *its line* is the racing line with the line's own margins, a car's line bias only on the
    straights;
  - *its racecraft* (:func:`_pass_or_follow`, :func:`_hold_lane`): it follows a slower car at a
    time gap, closes up in its slipstream before a straight and pulls out from there, commits
    to the pass until it is by (or gives it up before it has drawn alongside if the straight
    runs out), never steers into a car alongside and runs side by side on a straight, so a
    standing grid moves off together, two by two.
- :class:`PIDDriver` holds a target lateral offset (left, centre or right of the centre line)
  and a target speed, as the paper's slipstream-training opponents did.

Both steer with the same laws (:func:`_follow_path`, :func:`_follow_line`): pure pursuit of a
point a speed-scaled preview ahead, or tracking of a line known at the car's place, with yaw-rate
damping (on the yaw rate over the last step) and counter-steer in a slide, the front tyres
never past their peak slip. Each car's decision is its own, car by car in numba (the same
kernels' conventions as :mod:`sophy.sim.kernel`): it reads the other cars of its world but
nothing another car decided this step. ``NUMBA_DISABLE_JIT=1`` runs them as plain Python.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from sophy.sim.car import GRAVITY
from sophy.sim.kernel import JIT, along_gap, clamp, interp_at, peak_friction, resistance, wrap
from sophy.sim.reference import ReferenceLap, line_margin_m, reference_lap
from sophy.sim.world import World

YAW_DAMPING = 0.05
SLIDE_GAIN = 1.0
FADE_SPEED = 30.0  # above this speed (m/s) the damping terms fade as FADE_SPEED / v
HEADING_GAIN = 0.8  # line tracking: steer per rad of course-angle error
LATERAL_GAIN = 1.5  # line tracking: rejoin the line at this many m/s per m of lateral error...
REJOIN_SHARE = 0.15  # ... nor faster than this share of its speed
REJOIN_MPS = 2.0  # ... and never faster across the track than this, so a car rejoins gently
UNDERSTEER_SHARE = 0.5  # line tracking: feed forward this share of the peak slip angle per share of grip used
CORRECTION_SHARE = 0.7  # line tracking: the corrections to the line's own angle use at most this share of the grip
YAW_RATE_GAIN = 0.1  # line tracking: steer per rad/s of yaw rate off the line's
SPEED_GAIN = 0.6  # the PID drivers' pedal per m/s of speed error
ACCEL_GAIN = 5.0  # the AI's speed law: m/s^2 of acceleration asked per m/s below (or above) its target
FEEDBACK_DECEL = 6.0  # m/s^2: the most the speed law's feedback brakes, but...
CLOSING_MARGIN = 1.3  # ... this many times what a car closing on the one ahead needs to match its speed
SPEED_LEAD_S = 0.1  # the AI reads its speed target this far ahead: its pedal holds for a 0.1 s step
FRONT_SLIP_SHARE = 1.0  # the steering never asks the front tyres for more than this share of their peak slip
SLIDE_FROM_MPS = 5.0  # the slide ease counts side-slip from this speed, fully from twice it
SLIDE_EASE_RAD = math.radians(2.5)  # side-slip beyond this eases the pedal, to a fifth at twice it
ALONGSIDE_M = 1.0  # a car whose centre is within a car length plus this is alongside
PASS_MAX_CURVATURE = 1 / 250  # the AI pulls out to pass only where the next 2 s are this straight
LANE_GAP_M = 1.25  # the clearance the AI keeps to a car alongside
AI_EDGE_EXTRA_M = 0.25  # the AI keeps this much further from the edges than the racing line does
BIAS_FADE_RADIUS_M = 500.0  # a car's line bias is gone where the racing line bends tighter than this radius
YIELD_MPS = 2.0  # a car whose line is blocked by a car alongside and ahead drops this far below its speed
FOLLOW_GAP_M = 2.0  # the bumper gap the AI keeps to a car ahead at rest (a grid slot's is 3.4 m)...
FOLLOW_TIME_S = 0.25  # ... plus this many seconds of its speed
FOLLOW_GAIN = 0.6  # m/s of target speed per m of gap off that
SLIPSTREAM_TIME_S = 0.08  # ... or this many, closing up in the slipstream of a slower car before a straight
PULL_OUT_M = (1.0, 10.0)  # a pass starts from the slipstream, this close behind (bumper gap, m)...
PASS_LANE_GAP_M = 1.5  # ... into a lane this much clear of the car passed (m, side to side)...
PASS_FROM_MPS = 15.0  # ... and only from this speed (a grid does not start by passing)
AHEAD_M = 40.0  # a car further ahead than this (bumper to bumper) does not hold the AI up
STRAIGHT_SAMPLES = 5  # the points over the next 2 s at which the line must be straight to pass


#: The track's and the racing line's per-point fields the drivers read, by name (the ``ref_*``
#: fields are the racing line's, zeros for a driver without one), and the lap's length and spacing.
Line = namedtuple("Line", "x y heading curvature width_left width_right ref_offset ref_heading ref_curvature "
                          "ref_speed length_m ds_m")


def line_of(track, ref: ReferenceLap | None) -> Line:
    zeros = np.zeros(track.n_points)
    fields = {"offset": zeros, "heading": zeros, "curvature": zeros, "speed": zeros} if ref is None else {
        "offset": ref.offset, "heading": ref.heading, "curvature": ref.curvature, "speed": ref.speed}
    return Line(x=track.x, y=track.y, heading=track.heading, curvature=track.curvature, width_left=track.width_left,
                width_right=track.width_right, **{f"ref_{k}": np.ascontiguousarray(v, np.float64) for k, v in fields.items()},
                length_m=float(track.length_m), ds_m=float(track.ds_m))


#: The AI's per-car skill and state (flat, the driver's own arrays; ``pass_side`` is +1 passing
#: on the left, -1 right, 0 not passing), its edge margin and its car's size (m).
Skill = namedtuple("Skill", "pace line_bias pass_side margin length width ghost")


# ---------------------------------------------------------------------- the line, sampled
@njit(inline="always", **JIT)
def _at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m)


@njit(inline="always", **JIT)
def _angle_at(line, field, s):
    return interp_at(field, s, line.length_m, line.ds_m, True)


@njit(inline="always", **JIT)
def _preview(speed):
    """Pure-pursuit preview distance: short in hairpins, long at speed."""
    return clamp(0.45 * speed + 3.0, 6.0, 60.0)


@njit(inline="always", **JIT)
def _bias_at(line, bias, s):
    """A car's own line: its lateral bias off the racing line on the straights, none where the
    line bends (a line moved sideways through a corner at the limit's speed leaves the track)."""
    return bias * clamp(1.0 - abs(_at(line, line.ref_curvature, s)) * BIAS_FADE_RADIUS_M, 0.0, 1.0)


# ---------------------------------------------------------------------- steering laws
@njit(inline="always", **JIT)
def _hold_speed(k, st, target_speed):
    """The PID drivers' pedal: proportional to the speed error."""
    return clamp(SPEED_GAIN * (target_speed - math.hypot(st.vx[k], st.vy[k])), -1.0, 1.0)


@njit(inline="always", **JIT)
def _speed_law(k, st, ck, target_speed, accel_ff, max_decel):
    """The AI's pedal: the acceleration its speed profile asks for (``accel_ff``, m/s^2, fed
    forward) plus ``ACCEL_GAIN`` per m/s of speed error, turned into a pedal by the car's own
    forces: drive ``min(F_max, P / v)``, brake ``F_brake``, less drag and rolling resistance. Far
    below its target it is full throttle; in a braking zone it brakes at the profile's rate, so it
    reaches each corner at the corner's speed."""
    speed = math.hypot(st.vx[k], st.vy[k])
    # The feedback brakes no harder than ``max_decel``: braking for the profile is its feed
    # forward, and a full stamp on the brakes to hold a gap spins a car in a bend; only a car
    # closing on the one ahead brakes as hard as it must.
    feedback = max(ACCEL_GAIN * (target_speed - speed), -max_decel)
    force = ck.m * (accel_ff + feedback) + resistance(ck, speed, 1.0)
    if force >= 0.0:
        return min(force / min(ck.max_drive_force, ck.power / max(speed, 1.0)), 1.0)
    return max(force / ck.max_brake_force, -1.0)


@njit(inline="always", **JIT)
def _controls(k, st, ck, delta, pedal, racer, out):
    """Steering (never more than the tyres can hold) and ``pedal`` of car ``k`` for a road-wheel
    angle ``delta``, eased off in a slide.

    The built-in AI (``racer``) caps the front tyres' slip angle, the wheel's angle less the front
    axle's direction of travel, at their peak: the tyres never pass it, and counter-steer into a
    slide stays free; its slide ease counts side-slip from SLIDE_FROM_MPS (below it the side-slip
    is the low-speed geometry of a turning car, not a slide). The PID drivers keep their own cap:
    the kinematic angle of the grip-limited curvature plus part of the peak slip angle (less at
    speed)."""
    speed = math.hypot(st.vx[k], st.vy[k])
    beta = abs(math.atan2(st.vy[k], max(st.vx[k], 1.0)))
    if racer:
        front = math.atan2(st.vy[k] + ck.a * st.yaw_rate[k], max(st.vx[k], 1.0))
        slip_cap = FRONT_SLIP_SHARE * ck.lat_peak_slip
        delta = clamp(delta, front - slip_cap, front + slip_cap)
        beta *= clamp(speed / SLIDE_FROM_MPS - 1.0, 0.0, 1.0)
    else:
        v = max(speed, 1.0)
        load = (ck.m * GRAVITY + ck.k_down * v * v) / 4
        kappa_max = 0.95 * peak_friction(ck, load) * 4 * load / ck.m / (v * v)
        limit = math.atan(ck.L * kappa_max) + clamp(25.0 / v, 0.35, 1.0) * ck.lat_peak_slip
        delta = clamp(delta, -limit, limit)
    out[k, 0] = clamp(delta / ck.max_steer, -1.0, 1.0)
    out[k, 1] = pedal * clamp(1.0 - (beta - SLIDE_EASE_RAD) / SLIDE_EASE_RAD, 0.2, 1.0)


@njit(inline="always", **JIT)
def _follow_path(k, st, line, ck, target_s, target_offset, pedal, out):
    """Car ``k``'s actions: pure pursuit of the path point at ``target_s``, ``target_offset`` (a
    preview ahead of the car), and ``pedal`` (the PID drivers' law)."""
    v = max(math.hypot(st.vx[k], st.vy[k]), 1.0)
    psi = _angle_at(line, line.heading, target_s)
    px = _at(line, line.x, target_s) - math.sin(psi) * target_offset
    py = _at(line, line.y, target_s) + math.cos(psi) * target_offset
    dx, dy = px - st.x[k], py - st.y[k]
    c, s = math.cos(st.yaw[k]), math.sin(st.yaw[k])
    ahead = max(dx * c - dy * -s, 1.0)  # the target in the car's frame
    left = dx * -s + dy * c
    kappa = 2.0 * left / (ahead * ahead + left * left)
    # Yaw damping and counter-steer (along the body's side-slip when the rear steps out). Both
    # fade with speed: at 10 Hz a fast car answers within one step, and high gains oscillate.
    fade = min(1.0, FADE_SPEED / v)
    delta = math.atan(ck.L * kappa) - fade * YAW_DAMPING * (st.yaw_rate[k] - v * kappa)
    delta += fade * SLIDE_GAIN * math.atan2(st.vy[k], max(st.vx[k], 1.0))
    _controls(k, st, ck, delta, pedal, False, out)


@njit(inline="always", **JIT)
def _follow_line(k, st, ck, path_offset, path_heading, path_curvature, yaw_rate, pedal, out):
    """Car ``k``'s actions tracking a line known at its own place: ``path_offset`` (m, + left) and
    ``path_heading`` (world, rad) at its arc length, ``path_curvature`` a little ahead.

    Steering is the curvature's kinematic angle (feed-forward), less the course-angle error to
    the line and a capped correction of the lateral error (a Stanley law, its sideways speed
    capped, the two corrections together asking at most CORRECTION_SHARE of the grip), with
    yaw-rate damping and counter-steer that fade with speed. Unlike pure pursuit it does not cut
    a line that runs along a limit.

    The damping acts on ``yaw_rate``, the car's mean yaw rate over the last step
    (``World.step_yaw_rate``), not its present one: at speed the yaw answers a wheel angle within
    a step, so damping on the present yaw rate, which a held wheel angle reverses within the
    step, flipped the steering every step on a straight at 90 m/s; the mean does not see that
    cycle."""
    v = max(math.hypot(st.vx[k], st.vy[k]), 1.0)
    beta = math.atan2(st.vy[k], max(st.vx[k], 1.0))
    heading_error = (st.yaw[k] + beta - path_heading + math.pi) % (2 * math.pi) - math.pi
    rejoin_cap = min(REJOIN_MPS, REJOIN_SHARE * v)  # crawling off a grid slot it rejoins at walking pace
    rejoin = clamp(LATERAL_GAIN * (st.lateral[k] - path_offset), -rejoin_cap, rejoin_cap)
    lateral = math.atan(rejoin / (v + 2.0))
    fade = min(1.0, FADE_SPEED / v)
    # The front tyres' slip at the line's lateral acceleration, as a share of the peak slip.
    load = (ck.m * GRAVITY + ck.k_down * v * v) / 4
    grip_force = peak_friction(ck, load) * 4 * load
    grip_share = clamp(v * v * path_curvature * ck.m / grip_force, -1.0, 1.0)
    slip = UNDERSTEER_SHARE * grip_share * ck.lat_peak_slip
    grip_accel = grip_force / ck.m
    # The corrections ask for no more than CORRECTION_SHARE of the grip: the wheel angle of a
    # lateral acceleration is about (L / v^2 + the understeer fed forward per m/s^2) per m/s^2, so
    # at 60 m/s a degree of wheel is most of a road car's grip.
    per_accel = ck.L / (v * v) + UNDERSTEER_SHARE * ck.lat_peak_slip / grip_accel
    cap = CORRECTION_SHARE * grip_accel * per_accel
    correction = clamp(-fade * HEADING_GAIN * heading_error - lateral, -cap, cap)
    delta = math.atan(ck.L * path_curvature) + slip + correction
    delta -= fade * YAW_RATE_GAIN * (yaw_rate - v * path_curvature)
    delta += fade * SLIDE_GAIN * beta
    _controls(k, st, ck, delta, pedal, True, out)


@njit(**JIT)
def pid_actions(st, line, ck, cars, offset, speed, out):
    """The PID drivers' actions for ``cars``: pursue ``offset`` a preview ahead at ``speed``."""
    for k in cars:
        _follow_path(k, st, line, ck, st.s[k] + _preview(math.hypot(st.vx[k], st.vy[k])), offset[k],
                     _hold_speed(k, st, speed[k]), out)


# ---------------------------------------------------------------------- the built-in AI

@njit(inline="always", **JIT)
def _bumper_gap(s_i, s_j, length_m, car_length):
    """How far car j is ahead of car i along the lap, bumper to bumper (negative: behind)."""
    gap = wrap(s_j - s_i, length_m)
    if gap > length_m / 2:
        gap -= length_m
    return gap - car_length


@njit(inline="always", **JIT)
def _nearest_ahead(gi, base, n_cars, st, line, sk, lateral, behind_m):
    """The nearest car in the way of a car ``gi`` that drives at ``lateral`` (within a car width
    plus 0.6 m of it), from ``behind_m`` behind (bumper to bumper) to AHEAD_M ahead: its flat
    index (-1 if none) and bumper gap (the first on ties)."""
    best, jn = np.inf, -1
    for j in range(n_cars):
        gj = base + j
        gap = _bumper_gap(st.s[gi], st.s[gj], line.length_m, sk.length)
        if (gj != gi and st.active[gj] and gap > -behind_m and gap < AHEAD_M
                and abs(st.lateral[gj] - lateral) < sk.width + 0.6 and gap < best):
            best, jn = gap, gj
    return jn, best


@njit(inline="always", **JIT)
def _pass_or_follow(gi, base, n_cars, st, line, sk, target_n, target_v, free_ahead):
    """Brake for a slower car ahead, or pull out to pass it when there is room: car ``gi``'s
    target offset and speed, and the deceleration (m/s^2) it needs to match the speed of the
    car ahead before closing on it to FOLLOW_GAP_M (0 if none).

    A pass is a commitment: once out of the car's wake the passer keeps its side for as long as
    the car it passes is in the way of its own line, from AHEAD_M ahead to alongside, so it does
    not fall back in behind the moment it stops being blocked. It starts only where the next
    seconds are straight and free of braking (``free_ahead``), from the slipstream, into a free
    lane; where they end it goes on only if the passer's nose is past the other's middle (the
    corner is then its own), and is given up otherwise: the passer tucks in behind."""
    n_i = st.lateral[gi]
    v_i = math.hypot(st.vx[gi], st.vy[gi])
    tn, tv = target_n, target_v
    jn, best = _nearest_ahead(gi, base, n_cars, st, line, sk, n_i, 1.0)
    # Held up by a slower car before a straight: close up in its slipstream, pull out from there.
    held_up = jn >= 0 and math.hypot(st.vx[jn], st.vy[jn]) < target_v - 1.0 and free_ahead
    passing, jp = False, -1
    if sk.pass_side[gi] != 0:  # a pass under way: the car in the way of our own line
        jp, gap_p = _nearest_ahead(gi, base, n_cars, st, line, sk, target_n, sk.length + ALONGSIDE_M)
        passing = jp >= 0 and (free_ahead or gap_p < -0.5 * sk.length)
    elif held_up and PULL_OUT_M[0] < best < PULL_OUT_M[1] and v_i > PASS_FROM_MPS:
        jp, passing = jn, True
    lane = sk.width + PASS_LANE_GAP_M
    wl = _at(line, line.width_left, st.s[gi]) - sk.width / 2 - 1.0
    wr = _at(line, line.width_right, st.s[gi]) - sk.width / 2 - 1.0
    if passing and sk.pass_side[gi] == 0:
        # The side is chosen once per pass (the one with more room), so the line does not
        # flick, and only into a lane free from alongside to the car passed and beyond.
        nj = st.lateral[jp]
        side = 1 if (wl - nj) > (nj + wr) else -1
        lane_n = min(nj + lane, wl) if side > 0 else max(nj - lane, -wr)
        jl, gap_l = _nearest_ahead(gi, base, n_cars, st, line, sk, lane_n, sk.length + ALONGSIDE_M)
        passing = jl < 0 or gap_l > best + PULL_OUT_M[1]
        if passing:
            sk.pass_side[gi] = side
    if passing:
        nj = st.lateral[jp]
        tn = min(nj + lane, wl) if sk.pass_side[gi] > 0 else max(nj - lane, -wr)
        # Follow whatever is in the passing lane; the car passed only while the two still overlap
        # across (a car half out of its wake is by it, not behind it).
        jf, gap_f = _nearest_ahead(gi, base, n_cars, st, line, sk, tn, 1.0)
        if jn >= 0 and (jn != jp or abs(st.lateral[jp] - n_i) < sk.width + 0.2) and best < gap_f:
            jf, gap_f = jn, best
    else:
        sk.pass_side[gi] = 0
        jf, gap_f = jn, best
    decel_need = 0.0
    if jf >= 0:
        vj = math.hypot(st.vx[jf], st.vy[jf])
        if v_i > vj:
            decel_need = (v_i * v_i - vj * vj) / (2.0 * max(gap_f - FOLLOW_GAP_M, 0.5))
        # Hold a gap of FOLLOW_GAP_M plus FOLLOW_TIME_S at speed (SLIPSTREAM_TIME_S held up
        # before a straight): under a grid slot's standing gap, so a standing grid moves off
        # together instead of one car at a time.
        gap_time = SLIPSTREAM_TIME_S if held_up else FOLLOW_TIME_S
        tv = min(tv, vj + FOLLOW_GAIN * (gap_f - (FOLLOW_GAP_M + gap_time * v_i)))
    return tn, tv, decel_need


@njit(inline="always", **JIT)
def _hold_lane(gi, base, n_cars, st, line, sk, tn, tv, straight_ahead):
    """Never steer into a car alongside: with a car overlapping (centres within a car length
    plus ALONGSIDE_M), keep the target at least a car width plus LANE_GAP_M off its side (the
    lane's bounds are returned with the target and the speed). On a straight the two run side
    by side (a standing grid moves off so, two by two); into a bend a car whose line is blocked
    so by a car ahead of it lifts, to tuck in behind; a car squeezed closer than the lane allows
    by a car level or ahead lifts anywhere."""
    s_i, n_i = st.s[gi], st.lateral[gi]
    keep = sk.width + LANE_GAP_M
    upper, lower = np.inf, -np.inf
    squeezed_by = np.inf  # the speed of the slowest car alongside, level or ahead, too close across
    for j in range(n_cars):
        gj = base + j
        side = st.lateral[gj] - n_i
        gap = along_gap(st.s[gj], s_i, line.length_m)
        if gj != gi and st.active[gj] and _alongside(gap, side, sk):
            if side > 0:
                upper = min(upper, st.lateral[gj] - keep)
            else:
                lower = max(lower, st.lateral[gj] + keep)
            if abs(side) < sk.width + 0.5 * LANE_GAP_M and gap > -0.5:
                squeezed_by = min(squeezed_by, math.hypot(st.vx[gj], st.vy[gj]))
    # Closer across than the lane allows (in a fast bend neither can move over in time): the car
    # not ahead lifts, so the two come apart along the track instead.
    if squeezed_by < np.inf:
        tv = min(tv, squeezed_by - YIELD_MPS)
    if lower > upper:  # boxed in on both sides: hold the present line
        held = n_i
    else:
        held = min(max(tn, lower), upper)
    if not abs(held - tn) > 0.5 or straight_ahead:
        return held, tv, lower, upper
    # Blocked by a car ahead (its centre in front): give the corner up.
    slower = np.inf
    for j in range(n_cars):
        gj = base + j
        side = st.lateral[gj] - n_i
        gap = along_gap(st.s[gj], s_i, line.length_m)
        if (gj != gi and st.active[gj] and _alongside(gap, side, sk) and gap > 0
                and (side > 0) == (tn > held)):
            slower = min(slower, math.hypot(st.vx[gj], st.vy[gj]))
    if slower < np.inf:
        tv = min(tv, slower - YIELD_MPS)
    return held, tv, lower, upper


@njit(inline="always", **JIT)
def _alongside(centre_gap, side, sk):
    """Whether a car ``centre_gap`` m along and ``side`` m across is alongside: beside within a
    car length plus ALONGSIDE_M, or so close across that the bodies would touch within a car
    length plus 0.2 m along (a squeeze, which must open again, not a car to follow)."""
    beside = abs(side) > sk.width + 0.2 and abs(side) < 2 * sk.width + 2 * LANE_GAP_M
    squeezed = abs(side) <= sk.width + 0.2 and abs(centre_gap) < sk.length + 0.2
    return (abs(centre_gap) < sk.length + ALONGSIDE_M and beside) or squeezed


@njit(**JIT)
def ai_actions(st, line, ck, sk, n_worlds, n_cars, cars, out):
    """The built-in AI's actions for ``cars`` (flat indices) into ``out[n, 2]``."""
    # The traffic rules apply to every car in a world of several, whether or not any is blocked:
    # a car out of the wake of the one it passes is blocked by nobody and must still hold its lane.
    # Ghost worlds (time trials) have no traffic: their cars pass through each other unseen.
    for k in cars:
        traffic = n_cars > 1 and not sk.ghost[k // n_cars]
        s, v = st.s[k], math.hypot(st.vx[k], st.vy[k])
        v5 = max(v, 5.0)
        pace = sk.pace[k]
        # The speed profile a step ahead, and its acceleration over the step (d(v^2)/2ds).
        s_lead = s + v5 * SPEED_LEAD_S
        profile_v = pace * _at(line, line.ref_speed, s_lead)
        ahead_v = pace * _at(line, line.ref_speed, s_lead + v5 * 0.1)
        accel_ff = (ahead_v * ahead_v - profile_v * profile_v) / (2.0 * v5 * 0.1)
        target_v = profile_v
        look = s + _preview(v)
        lo = sk.margin - _at(line, line.width_right, look)  # never aim outside the line's own margin
        hi = _at(line, line.width_left, look) - sk.margin
        line_n = clamp(_at(line, line.ref_offset, look) + _bias_at(line, sk.line_bias[k], look), lo, hi)
        target_n = line_n
        decel_need = 0.0
        lane_lo, lane_hi = -np.inf, np.inf
        if traffic:
            # Pass only where the line is not braking: never dive off-line into a braking zone.
            # Nor in a bend: off the line at speed in a curve or chicane the car cannot hold it.
            straight_ahead = True
            for q in range(STRAIGHT_SAMPLES):
                straight_ahead = straight_ahead and abs(_at(line, line.curvature, s + v5 * (0.5 * q))) < PASS_MAX_CURVATURE
            free_ahead = straight_ahead and pace * _at(line, line.ref_speed, s + v5 * 2.0) >= v - 0.5
            base = (k // n_cars) * n_cars
            target_n, target_v, decel_need = _pass_or_follow(k, base, n_cars, st, line, sk, target_n, target_v,
                                                             free_ahead)
            target_n, target_v, lane_lo, lane_hi = _hold_lane(k, base, n_cars, st, line, sk, target_n, target_v,
                                                              straight_ahead)
        target_n = clamp(target_n, lo, hi)
        # Traffic that slows the car sets its own speed: the profile's acceleration is not fed then.
        pedal = _speed_law(k, st, ck, target_v, accel_ff if target_v >= profile_v else min(accel_ff, 0.0),
                           max(FEEDBACK_DECEL, CLOSING_MARGIN * decel_need))
        # Traffic (passing, holding a lane) moves the whole line sideways by what it moved the
        # look-ahead point; the line tracker rejoins it at no more than REJOIN_MPS across.
        here_lo = sk.margin - _at(line, line.width_right, s)
        here_hi = _at(line, line.width_left, s) - sk.margin
        moved_n = _at(line, line.ref_offset, s) + _bias_at(line, sk.line_bias[k], s) + (target_n - line_n)
        # The lane a car alongside leaves holds here too, not only at the look-ahead point; the
        # track's edges hold over it (a car squeezed there lifts, in _hold_lane, rather than leave).
        path_n = clamp(moved_n, lane_lo, lane_hi) if lane_lo <= lane_hi else st.lateral[k]
        held = abs(path_n - moved_n) > 0.05
        path_n = clamp(path_n, here_lo, here_hi)
        if held:
            # A path held off a car alongside runs along the track, not across it with the racing
            # line, at a curvature of k / (1 - k n) at ``n`` m off the centre line (tighter inside).
            centre = _at(line, line.curvature, s + 0.1 * v5)
            heading, kappa = _angle_at(line, line.heading, s), centre / max(1.0 - centre * path_n, 0.2)
        else:
            heading, kappa = _angle_at(line, line.ref_heading, s), _at(line, line.ref_curvature, s + 0.1 * v5)
        _follow_line(k, st, ck, path_n, heading, kappa, st.step_yaw_rate[k], pedal, out)


def _cars(world: World, cars) -> np.ndarray:
    return np.arange(world.n) if cars is None else np.asarray(cars, np.int64).reshape(-1)


class BuiltinAI:
    """The game's built-in AI: a racer on the reference line at a fraction of its speed
    (the module docstring says how it drives).

    Args:
        world: the world whose cars it may drive.
        pace: fraction of the reference speed profile (default: the track's ``ai_pace``, 0.88
            unless the track says otherwise).
        skill_std: per-car standard deviation of the pace (sampled at :meth:`resample`).
        line_std_m: per-car standard deviation of a lateral bias off the racing line.
        seed: RNG seed of the skill noise.
    """

    def __init__(
        self,
        world: World,
        pace: float | None = None,
        skill_std: float = 0.015,
        line_std_m: float = 0.3,
        seed: int = 0,
        ref: ReferenceLap | None = None,
    ):
        pace = world.track.ai_pace if pace is None else float(pace)
        if not 0.1 <= pace <= 1.05:
            raise ValueError(f"pace must be in [0.1, 1.05], got {pace}")
        self.world = world
        self.ref = ref or reference_lap(world.track, world.car)
        self.base_pace = pace
        self.skill_std = skill_std
        self.line_std_m = line_std_m
        self.rng = np.random.default_rng(seed)
        self.pace = np.full(world.n, pace)
        self.line_bias = np.zeros(world.n)
        self.pass_side = np.zeros(world.n, np.int64)  # +1 passing on the left, -1 right, 0 not passing
        self._line = line_of(world.track, self.ref)
        self._skill = Skill(pace=self.pace, line_bias=self.line_bias, pass_side=self.pass_side,
                            margin=line_margin_m(world.car) + AI_EDGE_EXTRA_M, length=world.car.length_m,
                            width=world.car.width_m, ghost=world.ghost)
        self._out = np.zeros((world.n, 2))
        self.resample()

    def resample(self, mask: np.ndarray | None = None, pace: float | None = None) -> None:
        """Draw new skill noise for the masked cars (all by default), around ``pace``."""
        sel = np.ones(self.world.n, bool) if mask is None else np.asarray(mask, bool).reshape(-1)
        k = int(sel.sum())
        base = self.base_pace if pace is None else float(pace)
        self.pace[sel] = np.clip(base + self.skill_std * self.rng.standard_normal(k), 0.1, 1.05)
        self.line_bias[sel] = self.line_std_m * self.rng.standard_normal(k)

    def actions(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Actions ``[worlds, cars, 2]`` of the cars ``cars`` (flat indices; all by default),
        zeros for the others."""
        w = self.world
        self._out[:] = 0.0
        ai_actions(w.arrays, self._line, w.consts, self._skill, w.n_worlds, w.n_cars, _cars(w, cars), self._out)
        return w.grid(self._out.copy())


class PIDDriver:
    """Holds a lateral offset and a speed: the paper's PID opponents on a set line.

    ``offset_m`` is + left of the centre line; ``speed_mps`` is the target speed. Both can be
    per car (``[worlds, cars]``) or scalars.
    """

    def __init__(self, world: World, offset_m: float | np.ndarray = 0.0, speed_mps: float | np.ndarray = 30.0):
        self.world = world
        self._line = line_of(world.track, None)
        self.set_targets(offset_m, speed_mps)

    def set_targets(self, offset_m: float | np.ndarray, speed_mps: float | np.ndarray) -> None:
        shape = (self.world.n_worlds, self.world.n_cars)
        self.offset = np.broadcast_to(np.asarray(offset_m, float), shape).reshape(-1).copy()
        self.speed = np.broadcast_to(np.asarray(speed_mps, float), shape).reshape(-1).copy()

    def actions(self, cars: np.ndarray | None = None) -> np.ndarray:
        """Actions ``[worlds, cars, 2]`` of ``cars`` (all by default), zeros for the others."""
        w = self.world
        out = np.zeros((w.n, 2))
        pid_actions(w.arrays, self._line, w.consts, _cars(w, cars), self.offset, self.speed, out)
        return w.grid(out)

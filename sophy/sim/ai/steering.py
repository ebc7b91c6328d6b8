"""The drivers' steering laws: pure pursuit (the PID drivers) and line tracking (the built-in AI),
and the command each turns into, never past what the front tyres hold."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sophy.sim.ai.line import angle_at, at, preview
from sophy.sim.car import GRAVITY
from sophy.sim.kernel import JIT, clamp, peak_friction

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
FRONT_SLIP_SHARE = 1.0  # the steering never asks the front tyres for more than this share of their peak slip
SLIDE_FROM_MPS = 5.0  # the slide ease counts side-slip from this speed, fully from twice it
SLIDE_EASE_RAD = math.radians(2.5)  # side-slip beyond this eases the pedal, to a fifth at twice it


@njit(inline="always", **JIT)
def _hold_speed(k, st, target_speed):
    """The PID drivers' pedal: proportional to the speed error."""
    return clamp(SPEED_GAIN * (target_speed - math.hypot(st.vx[k], st.vy[k])), -1.0, 1.0)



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
    psi = angle_at(line, line.heading, target_s)
    px = at(line, line.x, target_s) - math.sin(psi) * target_offset
    py = at(line, line.y, target_s) + math.cos(psi) * target_offset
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
def follow_line(k, st, ck, path_offset, path_heading, path_curvature, yaw_rate, pedal, out):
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
        _follow_path(k, st, line, ck, st.s[k] + preview(math.hypot(st.vx[k], st.vy[k])), offset[k],
                     _hold_speed(k, st, speed[k]), out)

"""A slow, obvious single-car reference of the dynamics in ``sophy/sim/dynamics.py``.

Scalar Python (``math`` only), one tyre at a time, written from the model description rather than
from the batched code. The batched integrator must match it.
"""

from __future__ import annotations

import math

from sophy.sim.car import AIR_DENSITY, GRAVITY, CarParams


def magic(b: float, c: float, d: float, x: float) -> float:
    return d * math.sin(c * math.atan(b * x))


class ReferenceCar:
    def __init__(self, car: CarParams, vx: float):
        self.car = car
        self.x = self.y = self.yaw = 0.0
        self.vx, self.vy, self.r = vx, 0.0, 0.0
        self.steer = 0.0
        self.ax = self.ay = 0.0

    def frame(self, steer_cmd: float, pedal: float, dt: float = 1 / 60) -> None:
        c = self.car
        a, b, L = c.cg_to_front_m, c.wheelbase_m - c.cg_to_front_m, c.wheelbase_m
        m = c.mass_kg
        # steering rate limit
        target = max(-1.0, min(1.0, steer_cmd)) * math.radians(c.max_steer_deg)
        step = math.radians(c.steer_rate_deg_s) * dt
        self.steer += max(-step, min(step, target - self.steer))
        throttle, brake = max(pedal, 0.0), max(-pedal, 0.0)
        v = math.hypot(self.vx, self.vy)
        down = 0.5 * AIR_DENSITY * c.lift_area_m2 * v * v
        # loads: static + aero + quasi-static transfer
        front_axle = m * GRAVITY * b / L + down * c.aero_front_share - m * self.ax * c.cg_height_m / L
        rear_axle = m * GRAVITY * a / L + down * (1 - c.aero_front_share) + m * self.ax * c.cg_height_m / L
        lat = m * self.ay * c.cg_height_m / c.track_width_m
        loads = [
            front_axle / 2 - lat * c.roll_front_share,
            front_axle / 2 + lat * c.roll_front_share,
            rear_axle / 2 - lat * (1 - c.roll_front_share),
            rear_axle / 2 + lat * (1 - c.roll_front_share),
        ]
        loads = [max(fz, 0.0) for fz in loads]
        nominal = m * GRAVITY / 4
        pos = [(a, c.track_width_m / 2), (a, -c.track_width_m / 2), (-b, c.track_width_m / 2), (-b, -c.track_width_m / 2)]
        drive_total = throttle * min(c.max_drive_force_n, c.power_w / max(self.vx, 1.0))
        brake_total = brake * c.max_brake_force_n * (1.0 if self.vx > 0.05 else 0.0)
        b_lat = math.tan(math.pi / (2 * c.lat_shape_c)) / math.radians(c.lat_peak_slip_deg)
        fx_w, fy_w = [], []
        for i, (fz, (px, py)) in enumerate(zip(loads, pos)):
            mu = c.tyre_mu * (1 - c.tyre_load_sensitivity * (fz / nominal - 1))
            mu = max(mu, 0.3 * c.tyre_mu)
            fmax = mu * fz
            wvx = self.vx - self.r * py
            wvy = self.vy + self.r * px
            delta = self.steer if i < 2 else 0.0
            alpha = delta - math.atan2(wvy, max(abs(wvx), 1.0))
            fy0 = magic(b_lat, c.lat_shape_c, fmax, alpha)
            front = i < 2
            drive_share = (c.drive_front_share if front else 1 - c.drive_front_share) / 2
            brake_share = (c.brake_front_share if front else 1 - c.brake_front_share) / 2
            demand = drive_total * drive_share - brake_total * brake_share
            spare = math.sqrt(max(fmax * fmax - fy0 * fy0, 0.0))
            if demand >= 0:
                cap = spare * c.aid_level if c.traction_control else fmax
            else:
                cap = spare * c.aid_level if c.abs else fmax
            fx = max(-cap, min(cap, demand))
            lat_cap = math.sqrt(max(fmax * fmax - fx * fx, 0.0))
            fy = max(-lat_cap, min(lat_cap, fy0))
            fx_w.append(fx)
            fy_w.append(fy)
        fxf, fyf = fx_w[0] + fx_w[1], fy_w[0] + fy_w[1]
        fxr, fyr = fx_w[2] + fx_w[3], fy_w[2] + fy_w[3]
        cd, sd = math.cos(self.steer), math.sin(self.steer)
        resist = 0.0
        if self.vx > 0.01:
            resist = 0.5 * AIR_DENSITY * c.drag_area_m2 * v * v + c.rolling_resistance * (m * GRAVITY + down)
        fx_body = fxf * cd - fyf * sd + fxr - resist
        fy_body = fxf * sd + fyf * cd + fyr
        mz = a * (fxf * sd + fyf * cd) - b * fyr + c.track_width_m / 2 * ((fx_w[1] + fx_w[3]) - (fx_w[0] + fx_w[2]))
        ax, ay = fx_body / m, fy_body / m
        turn = self.r * dt  # the body frame turns: rotate the velocity exactly, then add forces
        vx = max(self.vx * math.cos(turn) + self.vy * math.sin(turn) + ax * dt, 0.0)
        vy = self.vy * math.cos(turn) - self.vx * math.sin(turn) + ay * dt
        r = self.r + mz / c.yaw_inertia_kgm2 * dt
        w = max(0.0, min(1.0, (v - 3.0) / 5.0))
        r_kin = vx * math.tan(self.steer) / L
        self.r = w * r + (1 - w) * r_kin
        self.vy = w * vy + (1 - w) * r_kin * b
        self.vx = vx
        self.x += (self.vx * math.cos(self.yaw) - self.vy * math.sin(self.yaw)) * dt
        self.y += (self.vx * math.sin(self.yaw) + self.vy * math.cos(self.yaw)) * dt
        self.yaw += self.r * dt
        self.ax += 0.5 * (ax - self.ax)
        self.ay += 0.5 * (ay - self.ay)

"""Batched dynamic single-track car model with four tyre loads.

One call of :func:`integrate_frame` advances every car by one physics frame (1/60 s).
The model, per car:

- **Chassis**: planar rigid body (x, y, yaw) with body-frame velocities ``vx, vy`` and yaw rate
  ``r``. Forces from the front and rear axles act on a single-track layout; each axle's force is
  the sum of its left and right tyre, so each tyre has its own load and slip angle.
- **Loads**: static split by CG position, aero downforce split by ``aero_front_share``, and
  quasi-static longitudinal (``m ax h / L``) and lateral (``m ay h / track``) load transfer from
  the last frame's filtered accelerations.
- **Tyres**: Pacejka magic formula ``D sin(C atan(B x))`` per tyre, with load-sensitive peak
  friction ``mu(Fz) = mu0 (1 - q (Fz/Fz0 - 1))`` and a surface grip factor (grass, run-off).
  Combined slip uses a friction ellipse: the resultant of ``Fx`` and ``Fy`` stays within
  ``Fmax``; the lateral force gets what the transmitted ``Fx`` leaves.
- **Powertrain**: throttle ``u > 0`` asks for ``u * min(F_max, P / v)``; brake ``u < 0`` asks for
  ``|u| * F_brake`` with a fixed front share. Traction control and ABS cap the driven or braking
  force of each tyre at ``aid_level`` times the grip its lateral force leaves,
  ``sqrt(Fmax^2 - Fy^2)``. Without aids
  the tyre saturates and its lateral grip collapses (a spin under full throttle).
- **Resistances**: aero drag (reduced by slipstream), rolling resistance, gravity along the slope
  and, on banked road, across it.
- **Steering**: the wheel angle follows the command at a bounded rate.
- **Low speed**: below ``BLEND_LO`` the yaw rate and side slip blend into the kinematic bicycle
  model, which keeps the explicit integration stable when slip angles are ill-defined.

Slip ratio. The model has no wheel-spin state, so the slip ratio is *estimated*: it is the slip
at which the longitudinal magic formula delivers the force the tyre actually transmits,
``kappa = tan(asin(Fx / Fx_max) / Cx) / Bx`` on the rising branch of the curve. When a demand
exceeds the available grip (possible only with the aids off) the tyre is sliding and the ratio
is reported past the peak, ``kappa_peak * (1 + 4 * excess)``, capped at 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sophy.sim.car import AIR_DENSITY, GRAVITY, CarParams

FRAME_DT = 1.0 / 60.0
FRAMES_PER_STEP = 6  # an agent step of the world
STEP_DT = FRAMES_PER_STEP * FRAME_DT  # 0.1 s
BLEND_LO = 3.0  # m/s: fully kinematic below
BLEND_HI = 8.0  # m/s: fully dynamic above
ACCEL_FILTER = 0.5  # first-order filter on the accelerations used for load transfer
MIN_LOAD_N = 0.0

# Tyre order everywhere: front-left, front-right, rear-left, rear-right.
TYRES = ("fl", "fr", "rl", "rr")


def rotate(x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` rotated by the angle whose cosine and sine are ``c`` and ``s``: with a car's yaw,
    its body frame to the world's; pass ``-s`` for the world to the body. The one frame rotation
    of the simulator, the env and the drivers."""
    return x * c - y * s, x * s + y * c


@dataclasses.dataclass
class CarState:
    """Struct of arrays for ``n`` cars (flat). Written in place by :func:`integrate_frame`."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    vx: np.ndarray  # body-frame forward speed (m/s)
    vy: np.ndarray  # body-frame leftward speed (m/s)
    yaw_rate: np.ndarray  # rad/s, + counter-clockwise
    steer: np.ndarray  # road-wheel angle (rad), + left
    ax: np.ndarray  # filtered body-frame specific force (m/s^2)
    ay: np.ndarray
    tyre_load: np.ndarray  # [n, 4] N
    slip_angle: np.ndarray  # [n, 4] rad
    slip_ratio: np.ndarray  # [n, 4] estimated, dimensionless
    throttle: np.ndarray  # last applied throttle in [0, 1]
    brake: np.ndarray  # last applied brake in [0, 1]

    @classmethod
    def zeros(cls, n: int) -> "CarState":
        z = lambda *s: np.zeros((n, *s))  # noqa: E731
        return cls(z(), z(), z(), z(), z(), z(), z(), z(), z(), z(4), z(4), z(4), z(), z())

    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)


class Dynamics:
    """Precomputed constants for one car class and the frame integrator."""

    def __init__(self, car: CarParams):
        self.car = car
        c = car
        self.m = c.mass_kg
        self.a = c.cg_to_front_m
        self.b = c.cg_to_rear_m
        self.L = c.wheelbase_m
        self.half_track = c.track_width_m / 2
        self.static_front = c.mass_kg * GRAVITY * self.b / self.L
        self.static_rear = c.mass_kg * GRAVITY * self.a / self.L
        self.nominal_load = c.mass_kg * GRAVITY / 4
        self.k_drag = 0.5 * AIR_DENSITY * c.drag_area_m2
        self.k_down = 0.5 * AIR_DENSITY * c.lift_area_m2
        self.lat_b, self.lat_c = c.lat_b, c.lat_shape_c
        self.long_b, self.long_c = c.long_b, c.long_shape_c
        # Wheel positions in the body frame (x forward, y left), tyre order fl, fr, rl, rr.
        self.wheel_x = np.array([self.a, self.a, -self.b, -self.b])
        self.wheel_y = np.array([self.half_track, -self.half_track, self.half_track, -self.half_track])
        self.drive_share = np.array(
            [c.drive_front_share / 2] * 2 + [(1 - c.drive_front_share) / 2] * 2
        )
        self.brake_share = np.array(
            [c.brake_front_share / 2] * 2 + [(1 - c.brake_front_share) / 2] * 2
        )
        self.max_steer = c.max_steer_rad
        self.steer_step = np.deg2rad(c.steer_rate_deg_s) * FRAME_DT
        self.aid_drive = c.aid_level if c.traction_control else None
        self.aid_brake = c.aid_level if c.abs else None

    # ------------------------------------------------------------------ pieces
    def tyre_loads(self, st: CarState, speed: np.ndarray) -> np.ndarray:
        c = self.car
        down = self.k_down * speed**2
        long_shift = self.m * st.ax * c.cg_height_m / self.L  # + moves load to the rear
        lat_shift = self.m * st.ay * c.cg_height_m / c.track_width_m  # + (left turn) loads the right
        front = 0.5 * (self.static_front + down * c.aero_front_share - long_shift)
        rear = 0.5 * (self.static_rear + down * (1 - c.aero_front_share) + long_shift)
        lf = lat_shift * c.roll_front_share
        lr = lat_shift * (1 - c.roll_front_share)
        out = st.tyre_load
        out[:, 0] = front - lf
        out[:, 1] = front + lf
        out[:, 2] = rear - lr
        out[:, 3] = rear + lr
        np.maximum(out, MIN_LOAD_N, out=out)
        return out

    def resistance(self, speed: np.ndarray, drag_scale: np.ndarray | float = 1.0) -> np.ndarray:
        """Aerodynamic drag plus rolling resistance (N); rolling resistance grows with downforce."""
        return self.k_drag * drag_scale * speed**2 + self.car.rolling_resistance * (self.m * GRAVITY + self.k_down * speed**2)

    def peak_friction(self, load: np.ndarray, surface_grip: np.ndarray) -> np.ndarray:
        """The load-sensitive peak friction coefficient of each tyre (the one friction law)."""
        c = self.car
        mu = c.tyre_mu * (1.0 - c.tyre_load_sensitivity * (load / self.nominal_load - 1.0))
        return np.maximum(mu, 0.3 * c.tyre_mu) * surface_grip

    def long_demand(self, throttle: np.ndarray, brake: np.ndarray, vx: np.ndarray) -> np.ndarray:
        """Per-tyre longitudinal force demand [n, 4] (N) from the pedals."""
        c = self.car
        drive = throttle * np.minimum(c.max_drive_force_n, c.power_w / np.maximum(vx, 1.0))
        # Brakes act only while rolling forward; a stopped car is held by the clamp vx >= 0.
        brake_f = brake * c.max_brake_force_n * (vx > 0.05)
        return drive[:, None] * self.drive_share - brake_f[:, None] * self.brake_share

    # ------------------------------------------------------------------ the frame
    # Over 60 lines on purpose: the simulator's hot path, six calls a step on every car; the
    # stages share a dozen [n, 4] temporaries that split functions would pass around or recompute.
    def integrate_frame(
        self,
        st: CarState,
        steer_cmd: np.ndarray,
        pedal_cmd: np.ndarray,
        surface_grip: np.ndarray,
        drag_scale: np.ndarray,
        slope: np.ndarray,
        dt: float = FRAME_DT,
        report_slip_ratio: bool = True,
        bank: np.ndarray | None = None,
    ) -> None:
        """Advance every car by ``dt``. Commands are in [-1, 1]; ``surface_grip`` is [n, 4].

        ``report_slip_ratio=False`` skips the slip-ratio estimate (an output only), for the
        frames of an agent step whose state nobody observes. ``bank`` is the road's bank angle
        across the car (rad, > 0 raises the car's right side), whose gravity component pushes
        the car to the left.
        """
        # Steering follows its command at a bounded rate.
        target = np.clip(steer_cmd, -1.0, 1.0) * self.max_steer
        st.steer += np.clip(target - st.steer, -self.steer_step, self.steer_step)
        delta = st.steer
        pedal = np.clip(pedal_cmd, -1.0, 1.0)
        throttle = np.maximum(pedal, 0.0)
        brake = np.maximum(-pedal, 0.0)
        st.throttle[:] = throttle
        st.brake[:] = brake

        vx, vy, r = st.vx, st.vy, st.yaw_rate
        speed = np.hypot(vx, vy)
        load = self.tyre_loads(st, speed)
        fmax = self.peak_friction(load, surface_grip) * load  # [n, 4]

        # Slip angles from the velocity of each wheel's contact patch.
        wvx = vx[:, None] - r[:, None] * self.wheel_y
        wvy = vy[:, None] + r[:, None] * self.wheel_x
        steer4 = np.zeros_like(wvx)
        steer4[:, 0] = delta
        steer4[:, 1] = delta
        alpha = steer4 - np.arctan2(wvy, np.maximum(np.abs(wvx), 1.0))
        st.slip_angle[:] = alpha
        bx = self.lat_b * alpha
        fy0 = fmax * np.sin(self.lat_c * np.arctan(bx))

        # Longitudinal force per tyre, capped by the aids or by saturation.
        demand = self.long_demand(throttle, brake, vx)
        safe_fmax = np.maximum(fmax, 1e-6)
        # The grip left over by the lateral force (friction ellipse, normalised to a circle).
        spare = np.sqrt(np.maximum(fmax * fmax - fy0 * fy0, 0.0))
        cap_drive = spare * self.aid_drive if self.aid_drive is not None else fmax
        cap_brake = spare * self.aid_brake if self.aid_brake is not None else fmax
        cap = np.where(demand >= 0, cap_drive, cap_brake)
        fx = np.clip(demand, -cap, cap)
        if report_slip_ratio:
            use = np.abs(fx) / safe_fmax
            # Only an unaided tyre can be asked for more than its grip: it then spins or locks.
            aided = np.where(demand >= 0, self.aid_drive is not None, self.aid_brake is not None)
            excess = np.where(aided, 0.0, np.maximum(np.abs(demand) / safe_fmax - 1.0, 0.0))
            kappa = np.tan(np.arcsin(np.minimum(use, 1.0)) / self.long_c) / self.long_b
            kappa = np.where(excess > 0, self.car.long_peak_slip_ratio * (1 + 4 * excess), kappa)
            st.slip_ratio[:] = np.sign(fx) * np.minimum(kappa, 1.0)
        # Friction ellipse: the lateral force gets what the transmitted Fx leaves of the grip.
        lat_cap = np.sqrt(np.maximum(fmax * fmax - fx * fx, 0.0))
        fy = np.clip(fy0, -lat_cap, lat_cap)

        fxf = fx[:, 0] + fx[:, 1]
        fyf = fy[:, 0] + fy[:, 1]
        fxr = fx[:, 2] + fx[:, 3]
        fyr = fy[:, 2] + fy[:, 3]
        cos_d, sin_d = np.cos(delta), np.sin(delta)
        resist = self.resistance(speed, drag_scale) * (vx > 0.01)
        grade = self.m * GRAVITY * slope / np.sqrt(1.0 + slope**2)
        force_x = fxf * cos_d - fyf * sin_d + fxr - resist - grade
        force_y = fxf * sin_d + fyf * cos_d + fyr
        if bank is not None:
            force_y = force_y + self.m * GRAVITY * np.sin(bank)
        yaw_moment = self.a * (fxf * sin_d + fyf * cos_d) - self.b * fyr
        yaw_moment += self.half_track * ((fx[:, 1] + fx[:, 3]) - (fx[:, 0] + fx[:, 2]))

        ax_spec = force_x / self.m
        ay_spec = force_y / self.m
        # The body frame turns by r*dt: rotate the velocity exactly (explicit Euler on the
        # vy*r, -vx*r terms would grow |v| by sqrt(1 + (r dt)^2) a frame, energy from nowhere
        # in a spin), then add the forces.
        cos_r, sin_r = np.cos(r * dt), np.sin(r * dt)
        vx_rot, vy_rot = rotate(vx, vy, cos_r, -sin_r)
        vx_new = vx_rot + ax_spec * dt
        vy_new = vy_rot + ay_spec * dt
        r_new = r + yaw_moment / self.car.yaw_inertia_kgm2 * dt
        np.maximum(vx_new, 0.0, out=vx_new)  # no reverse gear

        # Low-speed blend into the kinematic bicycle model.
        w = np.clip((speed - BLEND_LO) / (BLEND_HI - BLEND_LO), 0.0, 1.0)
        tan_d = np.tan(delta)
        r_kin = vx_new * tan_d / self.L
        vy_kin = r_kin * self.b
        st.yaw_rate[:] = w * r_new + (1 - w) * r_kin
        st.vy[:] = w * vy_new + (1 - w) * vy_kin
        st.vx[:] = vx_new

        cos_y, sin_y = np.cos(st.yaw), np.sin(st.yaw)
        vxw, vyw = rotate(st.vx, st.vy, cos_y, sin_y)
        st.x += vxw * dt
        st.y += vyw * dt
        st.yaw += st.yaw_rate * dt
        st.ax += ACCEL_FILTER * (ax_spec - st.ax)
        st.ay += ACCEL_FILTER * (ay_spec - st.ay)

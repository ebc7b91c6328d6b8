"""The car's compiled dynamics (``sim/kernel.py``, driven off any track) against the slow
reference, and against physical limits."""

import numpy as np
import pytest

from reference_dynamics import ReferenceCar
from sophy.sim.car import AIR_DENSITY, GRAVITY, get_car
from sophy.sim.dynamics import LooseCars, peak_friction
from sophy.sim.kernel import FRAME_DT


def scripted(k: int) -> tuple[float, float]:
    """Accelerate, brake, then a slalom at speed with throttle, then a braking turn."""
    t = k * FRAME_DT
    if t < 2.0:
        return 0.0, 1.0
    if t < 3.0:
        return 0.0, -0.6
    if t < 6.0:
        return 0.25 * np.sin(2.5 * t), 0.5
    return -0.15, -0.4


def launched(car, n, vx):
    """``n`` cars of ``car`` rolling straight at ``vx`` (m/s or an array), and their state."""
    cars = LooseCars(car, n, vx)
    return cars, cars.state


@pytest.mark.parametrize("car_name", ["gt3", "road", "x2019"])
def test_batched_matches_reference(car_name):
    car = get_car(car_name)
    dyn, st = launched(car, 3, 30.0)
    ref = ReferenceCar(car, 30.0)
    for k in range(480):
        steer, pedal = scripted(k)
        dyn.frames(steer, pedal)
        ref.frame(steer, pedal)
    got = np.array([st.x[0], st.y[0], st.yaw[0], st.vx[0], st.vy[0], st.yaw_rate[0]])
    want = np.array([ref.x, ref.y, ref.yaw, ref.vx, ref.vy, ref.r])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    # all batch rows are identical
    assert np.ptp(st.x) == 0 and np.ptp(st.yaw) == 0
    assert abs(ref.yaw) > 0.05 and ref.vx > 10  # the manoeuvre really turned and kept speed


def run_until(dyn, st, steer, pedal, seconds, stop=None):
    if stop is None:
        dyn.frames(steer, pedal, int(seconds / FRAME_DT))
        return seconds
    for k in range(int(seconds / FRAME_DT)):
        dyn.frames(steer, pedal)
        if stop is not None and stop(st):
            return k * FRAME_DT
    return seconds


@pytest.mark.parametrize("car_name", ["gt3", "road", "x2019"])
def test_braking_from_200_kph_within_grip_distance(car_name):
    car = get_car(car_name)
    v0 = 200 / 3.6
    dyn, st = launched(car, 1, v0)
    run_until(dyn, st, 0.0, -1.0, 20.0, stop=lambda s: s.vx[0] <= 0.0)
    distance = st.x[0]
    assert st.vx[0] == 0.0
    # Lower bound: the best the tyres could do, with peak mu (no load sensitivity loss), the
    # downforce at the initial speed all the way, plus drag at the initial speed.
    mu_peak = car.tyre_mu * (1 + car.tyre_load_sensitivity)
    k_down = 0.5 * AIR_DENSITY * car.lift_area_m2
    k_drag = 0.5 * AIR_DENSITY * car.drag_area_m2
    decel_max = mu_peak * (GRAVITY + k_down * v0**2 / car.mass_kg) + k_drag * v0**2 / car.mass_kg
    assert distance >= v0**2 / (2 * decel_max)
    # Upper bound: ABS keeps at least half of the grip with no downforce help.
    decel_min = 0.5 * car.tyre_mu * GRAVITY
    assert distance <= v0**2 / (2 * decel_min)
    assert abs(st.y[0]) < 0.5  # it stops straight


@pytest.mark.parametrize("car_name", ["gt3", "road"])
def test_steady_state_lateral_acceleration_within_grip(car_name):
    car = get_car(car_name)
    speeds = np.array([20.0, 30.0, 40.0])
    dyn, st = launched(car, 3, speeds)
    peak_ay = np.zeros(3)
    for _ in range(int(6 / FRAME_DT)):
        # hold speed roughly with a P-controller, full lock turn
        pedal = np.clip(0.5 * (speeds - st.vx), -1, 1)
        dyn.frames(1.0, pedal)
        peak_ay = np.maximum(peak_ay, np.abs(st.ay))
    v = np.hypot(st.vx, st.vy)
    limit = car.tyre_mu * (1 + car.tyre_load_sensitivity) * (GRAVITY + 0.5 * AIR_DENSITY * car.lift_area_m2 * v**2 / car.mass_kg)
    assert np.all(peak_ay <= limit * 1.02)
    assert np.all(peak_ay >= 0.5 * car.tyre_mu * GRAVITY)  # it really turned hard


@pytest.mark.parametrize("car_name", ["gt3", "road", "x2019"])
def test_top_speed_near_power_drag_balance(car_name):
    car = get_car(car_name)
    dyn, st = launched(car, 1, 60.0)
    run_until(dyn, st, 0.0, 1.0, 120.0)
    v_top = car.top_speed_estimate_mps()
    assert abs(st.vx[0] - v_top) / v_top < 0.03


def test_no_aids_spins_under_full_throttle_in_a_turn():
    import dataclasses

    car = dataclasses.replace(get_car("x2019"), traction_control=False, abs=False)
    dyn, st = launched(car, 1, 15.0)
    run_until(dyn, st, 0.4, 1.0, 3.0)
    aided, st2 = launched(get_car("x2019"), 1, 15.0)
    run_until(aided, st2, 0.4, 1.0, 3.0)
    slip = abs(np.arctan2(st.vy[0], st.vx[0]))
    slip_aided = abs(np.arctan2(st2.vy[0], st2.vx[0]))
    assert slip > 2 * slip_aided
    assert np.all(np.abs(st.slip_ratio[0, 2:]) > np.abs(st2.slip_ratio[0, 2:]))


def test_slip_ratio_estimate_inverts_the_longitudinal_curve():
    car = get_car("gt3")
    dyn, st = launched(car, 1, 20.0)
    run_until(dyn, st, 0.0, 0.3, 0.2)
    kappa = st.slip_ratio[0, 2]
    assert 0 < kappa < car.long_peak_slip_ratio
    # The magic formula at that slip gives back the force the tyre transmits: the pedal's demand
    # (here below the grip, so nothing is capped) over the tyre's peak force, on the rising branch.
    dyn = dyn.consts
    use = np.sin(dyn.long_c * np.arctan(dyn.long_b * kappa))
    load = st.tyre_load[0, 2]
    fmax = peak_friction(dyn, load) * load
    demand = 0.3 * min(car.max_drive_force_n, car.power_w / max(st.vx[0], 1.0)) * dyn.drive_share[2]
    assert 0 < demand < fmax
    assert use == pytest.approx(demand / fmax, rel=1e-6)
    assert dyn.long_b * kappa < np.tan(np.pi / (2 * dyn.long_c))  # before the peak

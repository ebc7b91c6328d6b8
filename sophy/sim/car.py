"""Car parameters: data from ``conf/car/*.yaml``, validated into a frozen dataclass."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sophy.core.errors import CarError
from sophy.core.paths import CONF_DIR

GRAVITY = 9.81
AIR_DENSITY = 1.225


@dataclasses.dataclass(frozen=True)
class CarParams:
    """One car class. SI units throughout; angles in radians unless the name says ``deg``."""

    name: str = "gt3"
    mass_kg: float = 1300.0
    yaw_inertia_kgm2: float = 1850.0
    wheelbase_m: float = 2.65
    cg_to_front_m: float = 1.35  # a; the rear distance is wheelbase - a
    cg_height_m: float = 0.45
    track_width_m: float = 1.62
    length_m: float = 4.6
    width_m: float = 2.0
    # Powertrain and brakes
    power_w: float = 370e3
    max_drive_force_n: float = 9000.0  # first-gear traction-independent limit
    drive_front_share: float = 0.0  # 0 = rear-wheel drive
    max_brake_force_n: float = 26000.0
    brake_front_share: float = 0.6
    # Aero: drag and downforce both proportional to v^2
    drag_area_m2: float = 1.1  # Cd * A
    lift_area_m2: float = 3.0  # Cl * A (downforce)
    aero_front_share: float = 0.45
    rolling_resistance: float = 0.015
    # Tyres: Pacejka magic formula, load-sensitive peak friction
    tyre_mu: float = 1.6
    tyre_load_sensitivity: float = 0.1  # mu drops by this fraction per +100% of nominal load
    lat_shape_c: float = 1.5
    lat_peak_slip_deg: float = 6.0
    long_shape_c: float = 1.65
    long_peak_slip_ratio: float = 0.1
    roll_front_share: float = 0.55  # share of lateral load transfer on the front axle
    # Steering
    max_steer_deg: float = 20.0
    steer_rate_deg_s: float = 240.0
    # Driver aids (car parameters; the agent cannot change them, as in GT)
    traction_control: bool = True
    abs: bool = True
    aid_level: float = 0.95  # share of the available longitudinal grip the aids allow

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type == "float" and not (isinstance(v, (int, float)) and np.isfinite(v)):
                raise CarError(f"car {self.name!r}: {f.name} must be a finite number, got {v!r}")
        positive = (
            "mass_kg yaw_inertia_kgm2 wheelbase_m cg_height_m track_width_m length_m width_m "
            "power_w max_drive_force_n max_brake_force_n tyre_mu lat_shape_c lat_peak_slip_deg "
            "long_shape_c long_peak_slip_ratio max_steer_deg steer_rate_deg_s aid_level"
        ).split()
        for key in positive:
            if getattr(self, key) <= 0:
                raise CarError(f"car {self.name!r}: {key} must be positive, got {getattr(self, key)}")
        if not 0 < self.cg_to_front_m < self.wheelbase_m:
            raise CarError(f"car {self.name!r}: cg_to_front_m must lie inside the wheelbase")
        for key in ("drive_front_share", "brake_front_share", "aero_front_share", "roll_front_share"):
            if not 0 <= getattr(self, key) <= 1:
                raise CarError(f"car {self.name!r}: {key} must lie in [0, 1]")

    # Derived quantities
    @property
    def cg_to_rear_m(self) -> float:
        return self.wheelbase_m - self.cg_to_front_m

    @property
    def lat_b(self) -> float:
        """Magic-formula stiffness factor B, placing the lateral force peak at the peak slip."""
        return float(np.tan(np.pi / (2 * self.lat_shape_c)) / np.deg2rad(self.lat_peak_slip_deg))

    @property
    def long_b(self) -> float:
        return float(np.tan(np.pi / (2 * self.long_shape_c)) / self.long_peak_slip_ratio)

    @property
    def max_steer_rad(self) -> float:
        return float(np.deg2rad(self.max_steer_deg))

    def top_speed_estimate_mps(self) -> float:
        """Speed where engine power equals drag plus rolling-resistance power (flat road)."""
        from scipy.optimize import brentq

        def surplus(v: float) -> float:
            drag = 0.5 * AIR_DENSITY * self.drag_area_m2 * v**2
            down = 0.5 * AIR_DENSITY * self.lift_area_m2 * v**2
            rr = self.rolling_resistance * (self.mass_kg * GRAVITY + down)
            return self.power_w - (drag + rr) * v

        return float(brentq(surplus, 1.0, 200.0))


def car_names() -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / "car").glob("*.yaml"))


def car_from_dict(spec: dict[str, Any], name: str | None = None) -> CarParams:
    spec = dict(spec)
    spec.setdefault("name", name or "car")
    known = {f.name for f in dataclasses.fields(CarParams)}
    unknown = sorted(set(spec) - known - {"description"})
    if unknown:
        raise CarError(f"car {spec['name']!r}: unknown parameter(s) {unknown}")
    spec.pop("description", None)
    try:
        return CarParams(**spec)
    except TypeError as exc:
        raise CarError(f"car {spec['name']!r}: {exc}") from None


def get_car(name_or_path: str) -> CarParams:
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = CONF_DIR / "car" / f"{name_or_path}.yaml"
        if not path.is_file():
            raise CarError(f"unknown car {name_or_path!r}; known cars: {', '.join(car_names())}")
    elif not path.is_file():
        raise CarError(f"car file {name_or_path!r} not found")
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        raise CarError(f"{path.name}: malformed YAML") from None
    if not isinstance(spec, dict):
        raise CarError(f"{path.name}: expected a mapping")
    return car_from_dict(spec, path.stem)

"""The race env's settings as one config node (``conf/env/*.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from sophy.env.delay import DelayConfig
from sophy.env.features import FeatureConfig


@dataclass
class EnvConfig:
    features: FeatureConfig = field(default_factory=FeatureConfig)
    delay: DelayConfig = field(default_factory=DelayConfig)
    #: Drop the N-step windows that contain a step hit by a network delay.
    filter_delayed: bool = True

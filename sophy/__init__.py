"""sophy: train and select champion-level racing agents the way GT Sophy was trained."""

__version__ = "0.1.0"


def _register_envs() -> None:
    import gymnasium

    if "sophy/Race-v0" not in gymnasium.registry:
        gymnasium.register(id="sophy/Race-v0", entry_point="sophy.env.race_env:RaceEnv")


_register_envs()

import os

import pytest

# Keep test caches and outputs out of the working tree's runs/.
os.environ.setdefault("SOPHY_RUNS_DIR", os.path.join(os.path.dirname(__file__), "..", "runs", "test"))


@pytest.fixture(scope="session")
def tracks():
    from sophy.sim.track import get_track

    return {name: get_track(name) for name in ("oval", "seaside", "maggiore", "sarthe")}

import os

import pytest

# Under xdist two test processes share the 2 cores: one torch thread each (and in the `sophy`
# commands they start), or their intra-op threads spin against each other.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

# Keep test caches and outputs out of the working tree's runs/; one folder per xdist worker, so
# that two workers never create the same MLflow store at once.
os.environ.setdefault("SOPHY_RUNS_DIR", os.path.join(os.path.dirname(__file__), "..", "runs", "test",
                                                     os.environ.get("PYTEST_XDIST_WORKER", "main")))


WHOLE_COMMAND_MODULES = ("test_train", "test_select", "test_demo", "test_cli")  # they run `sophy` commands


def pytest_collection_modifyitems(config, items):
    """Tests that start a Ray cluster share one xdist group: under ``--dist loadgroup`` they run
    one at a time on one worker, so two local clusters never compete for the same 2 CPUs.
    Longest first, so that both workers stay busy to the end: the Ray group, then the modules
    whose tests run whole ``sophy`` commands, then the rest, each in collection order."""
    for item in items:
        if item.get_closest_marker("ray"):
            item.add_marker(pytest.mark.xdist_group("ray"))

    def rank(item) -> int:
        if item.get_closest_marker("ray"):
            return 0
        return 1 if item.module.__name__.rsplit(".", 1)[-1] in WHOLE_COMMAND_MODULES else 2

    items.sort(key=rank)  # stable



@pytest.fixture(scope="session")
def tracks():
    from sophy.sim.track_io import get_track

    return {name: get_track(name) for name in ("oval", "seaside", "maggiore", "sarthe")}


SMOKE_FEATURES = {"n_course_points": 20, "max_nearby": 2}


def make_tiny_run(root, n=3):
    """A run folder with n random-init epoch checkpoints (tiny networks, smoke features)."""
    from sophy.agent.config import QRSACConfig
    from sophy.agent.qr_sac import QRSACLearner
    from sophy.env.features import FeatureConfig, FeatureSpec

    dim = FeatureSpec.default(FeatureConfig(**SMOKE_FEATURES)).size
    for k in range(1, n + 1):
        learner = QRSACLearner(dim, 2, QRSACConfig(hidden=[16, 16], batch_size=8, seed=k))
        learner.save(root / "checkpoints" / f"epoch_{k:04d}" / "checkpoint.pt",
                     extra={"epoch": k, "config": {"env": {"features": SMOKE_FEATURES}}})
    return root


@pytest.fixture
def tiny_run():
    return make_tiny_run

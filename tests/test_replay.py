"""N-step windows against a loop reference; stratified counts; the minimum fill; table storage."""

import numpy as np
import pytest

from sophy.core.batch import TransitionBatch
from sophy.replay import MultiTableReplay, NStepWriter, ReplayConfig, ReplayTable, StratifiedSampler, largest_remainder


def reference_windows(traj, n, gamma):
    """Slow reference: every N-step window of one trajectory, cut at its end.

    ``traj`` is a list of (obs, action, reward, next_obs) plus the end kind ('terminated',
    'truncated' or None for a trajectory still running).
    """
    steps, end = traj
    out = []
    last_start = len(steps) if end else len(steps) - n + 1
    for t in range(max(last_start, 0)):
        k = min(n, len(steps) - t)
        ret = sum(gamma**i * steps[t + i][2] for i in range(k))
        done = 1.0 if (end == "terminated" and t + k == len(steps)) else 0.0
        out.append((steps[t][0][0], steps[t][1][0], ret, steps[t + k - 1][3][0], done, gamma**k))
    return out


def run_writer(trajectories_per_stream, n, gamma):
    """Drive the writer with per-stream trajectory lists, all streams in lockstep."""
    s = len(trajectories_per_stream)
    writer = NStepWriter(s, 1, 1, n, gamma)
    flat = []
    for stream, trajs in enumerate(trajectories_per_stream):
        for steps, end in trajs:
            for i, st in enumerate(steps):
                last = i == len(steps) - 1
                flat.append((stream, st, last and end == "terminated", last and end == "truncated"))
    # lockstep: step j of every stream together; streams run out at different times
    per_stream = [[f for f in flat if f[0] == k] for k in range(s)]
    emitted = []
    for j in range(max(len(p) for p in per_stream)):
        obs = np.zeros((s, 1), np.float32)
        act = np.zeros((s, 1), np.float32)
        rew = np.zeros(s)
        nxt = np.zeros((s, 1), np.float32)
        term = np.zeros(s, bool)
        trunc = np.zeros(s, bool)
        active = np.zeros(s, bool)
        for k in range(s):
            if j < len(per_stream[k]):
                _, (o, a, r, no), te, tr = per_stream[k][j]
                obs[k], act[k], rew[k], nxt[k], term[k], trunc[k], active[k] = o[0], a[0], r, no[0], te, tr, True
        b = writer.add(obs, act, rew, nxt, term, trunc, active)
        emitted.extend(zip(b.obs[:, 0], b.action[:, 0], b.reward[:, 0], b.next_obs[:, 0], b.done[:, 0], b.discount[:, 0]))
    return emitted


def make_traj(rng, length, end, tag):
    steps = [((np.array([tag + i]), np.array([rng.uniform()]), float(rng.normal()), np.array([tag + i + 1]))) for i in range(length)]
    return steps, end


@pytest.mark.parametrize("n", [1, 3, 7])
def test_nstep_windows_match_loop_reference(n):
    rng = np.random.default_rng(n)
    gamma = 0.9
    streams = [
        [make_traj(rng, 10, "terminated", 0), make_traj(rng, 2, "truncated", 100), make_traj(rng, 9, None, 200)],
        [make_traj(rng, 5, "truncated", 1000), make_traj(rng, 1, "terminated", 1100)],
        [make_traj(rng, 20, None, 2000)],
    ]
    got = run_writer(streams, n, gamma)
    want = [w for trajs in streams for traj in trajs for w in reference_windows(traj, n, gamma)]
    key = lambda w: w[0]  # obs tags are unique
    got, want = sorted(got, key=key), sorted(want, key=key)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-6)


def test_window_never_crosses_trajectory_boundary_and_truncation_bootstraps():
    w = NStepWriter(1, 1, 1, 3, 0.5)
    one = lambda x: np.array([[x]], np.float32)
    out = []
    for i, (r, term, trunc) in enumerate([(1.0, False, False), (2.0, False, True), (4.0, False, False)]):
        out.append(w.add(one(i), one(0), np.array([r]), one(i + 1), np.array([term]), np.array([trunc])))
    first = out[1]  # truncation at step 1 flushes both open windows
    assert len(first) == 2 and len(out[2]) == 0
    np.testing.assert_allclose(first.reward[:, 0], [1.0 + 0.5 * 2.0, 2.0])
    np.testing.assert_allclose(first.discount[:, 0], [0.25, 0.5])
    np.testing.assert_allclose(first.next_obs[:, 0], [2.0, 2.0])  # the true final observation
    assert first.done.sum() == 0  # a time-out still bootstraps
    assert w.pending()[0] == 1  # the new trajectory starts fresh


def test_the_writer_given_rows_and_stream_indices_emits_what_full_arrays_do():
    """A caller that steps some streams passes their rows and indices (``streams``), in any
    order; the windows, labels and candidates are those of the same steps given as full arrays."""
    rng = np.random.default_rng(3)
    s, dim = 9, 4
    full_w, rows_w = NStepWriter(s, dim, 2, 3, 0.9), NStepWriter(s, dim, 2, 3, 0.9)
    emitted = 0
    for _ in range(40):
        obs, nxt = rng.normal(size=(s, dim)).astype(np.float32), rng.normal(size=(s, dim)).astype(np.float32)
        act, rew = rng.uniform(-1, 1, (s, 2)).astype(np.float32), rng.normal(size=s)
        term, trunc = rng.uniform(size=s) < 0.05, rng.uniform(size=s) < 0.1
        label = np.where(rng.uniform(size=(s, 1)) < 0.5, rng.uniform(-1, 1, (s, 2)), np.nan).astype(np.float32)
        props = rng.uniform(-1, 1, (s, 2, 2)).astype(np.float32)
        stepped = rng.permutation(s)[: rng.integers(1, s + 1)]  # the streams stepped, in any order
        learning = rng.uniform(size=stepped.size) < 0.8  # of those, the ones recorded
        active = np.zeros(s, bool)
        active[stepped[learning]] = True
        a = full_w.add(obs, act, rew, nxt, term, trunc, active, teacher_action=label, next_proposals=props)
        b = rows_w.add(obs[stepped], act[stepped], rew[stepped], nxt[stepped], term[stepped], trunc[stepped],
                       learning, teacher_action=label[stepped], next_proposals=props[stepped], streams=stepped)
        np.testing.assert_array_equal(full_w.last_streams, rows_w.last_streams)
        for field in TransitionBatch._fields:
            x, y = getattr(a, field), getattr(b, field)
            assert (x is None) == (y is None), field
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=field)
        emitted += len(a)
    assert emitted > 40


def test_largest_remainder_rounding():
    np.testing.assert_array_equal(largest_remainder(10, [1, 1, 1]), [4, 3, 3])
    np.testing.assert_array_equal(largest_remainder(256, [0.5, 0.3, 0.2]), [128, 77, 51])
    np.testing.assert_array_equal(largest_remainder(7, [0, 1]), [0, 7])
    for total in range(1, 50):
        c = largest_remainder(total, [0.37, 0.21, 0.42, 0.0])
        assert c.sum() == total and c[3] == 0
        quota = total * np.array([0.37, 0.21, 0.42, 0.0])
        assert np.all(np.abs(c - quota) < 1.0)
    with pytest.raises(ValueError):
        largest_remainder(4, [0, 0])


def fill(table, n, value):
    table.add(TransitionBatch(
        obs=np.full((n, 2), value, np.float32), action=np.zeros((n, 1), np.float32),
        reward=np.full((n, 1), value, np.float32), next_obs=np.zeros((n, 2), np.float32),
        done=np.zeros((n, 1), np.float32), discount=np.ones((n, 1), np.float32)))


def test_every_stratified_batch_holds_exact_counts():
    shares = {"race_1v1": 0.45, "grid_start": 0.35, "time_trial": 0.2}
    tables = {name: ReplayTable(name, 100, 2, 1) for name in shares}
    for i, (name, t) in enumerate(tables.items()):
        fill(t, 30 + i, float(i))
    sampler = StratifiedSampler(tables, shares, 101, seed=0)
    want = largest_remainder(101, list(shares.values()))
    for _ in range(20):
        batch = sampler.sample()
        got = np.bincount(batch.table, minlength=3)
        np.testing.assert_array_equal(got, want)
        # each row really comes from its tagged table
        np.testing.assert_array_equal(batch.reward[:, 0], batch.table.astype(np.float32))


def test_short_table_share_moves_to_ready_tables():
    tables = {n: ReplayTable(n, 50, 2, 1) for n in ("a", "b", "c")}
    fill(tables["a"], 10, 0.0)
    fill(tables["c"], 10, 2.0)
    sampler = StratifiedSampler(tables, {"a": 0.5, "b": 0.25, "c": 0.25}, 64)
    batch = sampler.sample()
    assert sampler.last_counts == {"a": 43, "b": 0, "c": 21}
    assert len(batch) == 64
    fill(tables["b"], 1, 1.0)
    sampler.sample()
    assert sampler.last_counts == {"a": 32, "b": 16, "c": 16}


def test_table_ring_float16_and_unwritten_rows():
    t = ReplayTable("x", 5, 2, 1, obs_dtype="float16")
    assert np.isnan(t.obs).all()  # unwritten storage reads as NaN
    fill(t, 7, 1.5)
    assert len(t) == 5 and t.inserted == 7 and t.obs.dtype == np.float16
    b = t.sample(8, np.random.default_rng(0))
    # handed over as stored: the learner widens float16 in torch (numpy's cast is slow)
    assert b.obs.dtype == b.next_obs.dtype == np.float16 and np.all(b.obs == 1.5)
    assert b.action.dtype == b.reward.dtype == np.float32
    with pytest.raises(ValueError):
        ReplayTable("y", 5, 2, 1, obs_dtype="int8")


def test_replay_waits_for_min_fill_then_gives_the_batches_asked_for():
    cfg = ReplayConfig(capacity_per_table=1000, min_fill=40)
    replay = MultiTableReplay(cfg, {"a": 1.0, "b": 1.0}, 2, 1, batch_size=10)
    fill(replay.tables["a"], 39, 0.0)
    assert not replay.ready() and list(replay.batches(5)) == []
    fill(replay.tables["b"], 1, 1.0)  # 40 inserted: the minimum fill
    batches = list(replay.batches(3))
    assert len(batches) == 3 and all(len(b) == 10 for b in batches)
    assert replay.sampled == 30
    with pytest.raises(KeyError):
        replay.add("nowhere", batches[0])


def test_new_shares_apply_from_the_next_batch_and_a_decayed_table_is_a_last_resort():
    tables = {n: ReplayTable(n, 50, 2, 1) for n in ("demo", "time_trial")}
    fill(tables["demo"], 20, 0.0)
    sampler = StratifiedSampler(tables, {"demo": 0.5, "time_trial": 0.5}, 40)
    sampler.sample()
    assert sampler.last_counts == {"demo": 40, "time_trial": 0}  # the short table's share moves on
    sampler.set_shares({"demo": 0.0, "time_trial": 1.0})
    sampler.sample()  # only the zero-share table holds data: sample it rather than stop
    assert sampler.last_counts == {"demo": 40, "time_trial": 0}
    fill(tables["time_trial"], 5, 1.0)
    batch = sampler.sample()
    assert sampler.last_counts == {"demo": 0, "time_trial": 40} and np.all(batch.reward == 1.0)
    sampler.set_shares({"demo": 0.25, "time_trial": 0.75})
    sampler.sample()
    assert sampler.last_counts == {"demo": 10, "time_trial": 30}
    with pytest.raises(ValueError, match="do not match"):
        sampler.set_shares({"demo": 1.0})


def test_the_writer_clears_streams_given_by_index_or_by_mask():
    by_index, by_mask = NStepWriter(6, 3, 2, 3, 0.9), NStepWriter(6, 3, 2, 3, 0.9)
    for w in (by_index, by_mask):
        for _ in range(2):
            w.add(np.ones((6, 3), np.float32), np.zeros((6, 2), np.float32), np.ones(6), np.ones((6, 3), np.float32),
                  np.zeros(6, bool), np.zeros(6, bool))
    by_index.clear(np.array([4, 1]))
    by_mask.clear(np.isin(np.arange(6), [1, 4]))
    np.testing.assert_array_equal(by_index.pending(), by_mask.pending())
    assert by_index.pending()[1] == by_index.pending()[4] == 0 and by_index.pending()[0] == 2
    by_index.clear()
    assert not np.any(by_index.pending())

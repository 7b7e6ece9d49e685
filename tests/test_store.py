import sqlite3

import numpy as np
import pytest
import sqlite_utils

from coadapt_lab.episodes import Episode
from coadapt_lab.errors import NotFound
from coadapt_lab.store import SCHEMA_VERSION, Store, migrations


def make_episode(n_steps=5, seed=0):
    rng = np.random.default_rng(seed)
    return Episode(
        observations=rng.normal(size=(n_steps + 1, 43)).astype(np.float32),
        actions=rng.uniform(-1, 1, (n_steps, 18)).astype(np.float32),
        rewards=rng.normal(size=n_steps).astype(np.float32),
        terminated=False,
        truncated=True,
    )


def test_migrations_create_the_schema_and_record_the_version(tmp_path):
    store = Store(tmp_path / "db.sqlite")
    assert set(store.db.table_names()) >= {"designs", "episodes", "checkpoints", "events"}
    assert store.schema_version() == SCHEMA_VERSION
    assert store.db.execute("pragma journal_mode").fetchone()[0] == "wal"
    columns = {c.name: c.type for c in store.db["episodes"].columns}
    assert columns["observations"] == "BLOB" and columns["n_steps"] == "INTEGER"


def test_reopening_does_not_reapply_migrations(tmp_path):
    Store(tmp_path / "db.sqlite").close()
    store = Store(tmp_path / "db.sqlite")
    assert [m.name for m in migrations.applied(store.db)] == ["m001_initial_schema", "m002_walk_summary"]


def test_migrating_an_empty_database_that_predates_the_tool(tmp_path):
    db = sqlite_utils.Database(tmp_path / "old.sqlite")
    db["unrelated"].insert({"x": 1})
    db.close()
    store = Store(tmp_path / "old.sqlite")
    assert "designs" in store.db.table_names() and "unrelated" in store.db.table_names()


def test_episode_arrays_round_trip_exactly(tmp_path):
    store = Store(tmp_path / "db.sqlite")
    design = store.add_design({"a": 1.0}, "initial")
    episode = make_episode()
    episode_id = store.add_episode(design, episode)
    back = store.episode(episode_id)
    for name, array in episode.arrays().items():
        assert np.array_equal(back.arrays()[name], array)
    assert back.sha256() == episode.sha256()
    assert store.counts()[design] == (1, 5, pytest.approx(episode.episode_return))


def test_duplicate_episode_hash_is_refused(tmp_path):
    store = Store(tmp_path / "db.sqlite")
    design = store.add_design({"a": 1.0}, "initial")
    store.add_episode(design, make_episode())
    assert store.has_episode_hash(make_episode().sha256())
    with pytest.raises(sqlite3.IntegrityError):
        store.add_episode(design, make_episode())


def test_unknown_design_is_not_found(tmp_path):
    with pytest.raises(NotFound, match="design-0042"):
        Store(tmp_path / "db.sqlite").design(42)

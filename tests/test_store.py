import json
import sqlite3

import numpy as np
import pytest
import sqlite_utils

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.errors import NotFound
from coadapt_lab.project.store import SCHEMA_VERSION, Store, m001_initial_schema, migrations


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
    assert [m.name for m in migrations.applied(store.db)] == [
        "m001_initial_schema",
        "m002_walk_summary",
        "m003_quarantine",
        "m004_build_records",
    ]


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
    assert store.episode_with_hash(make_episode().sha256()) == (1, False)
    with pytest.raises(sqlite3.IntegrityError):
        store.add_episode(design, make_episode())


def test_unknown_design_is_not_found(tmp_path):
    with pytest.raises(NotFound, match="design-0042"):
        Store(tmp_path / "db.sqlite").design(42)


def walking_episode(purpose, forward, height):
    poses = np.zeros((11, 7), np.float32)
    poses[:, 0] = np.linspace(0.0, forward, 11)
    poses[:, 2] = height
    poses[:, 6] = 1.0
    return Episode(
        observations=np.zeros((11, 43), np.float32),
        actions=np.full((10, 18), forward, np.float32),  # distinct content per episode
        rewards=np.full(10, forward, np.float32),
        terminated=False,
        truncated=True,
        base_poses=poses,
        purpose=purpose,
    )


def test_the_walk_summary_migration_fills_in_episodes_stored_before_it(tmp_path):
    db = sqlite_utils.Database(tmp_path / "db.sqlite")
    first_release = sqlite_utils.Migrations("coadapt_lab")
    first_release()(m001_initial_schema)
    first_release.apply(db)
    db["designs"].insert(
        {"id": 1, "created_at": "t", "origin": "initial", "params": "{}", "status": "active"}
    )
    episode = walking_episode("eval", 0.8, 0.24)
    arrays = episode.arrays()
    db["episodes"].insert(
        {
            "design_id": 1,
            "source": "adapter",
            "purpose": "eval",
            "created_at": "t",
            "n_steps": 10,
            "return": 8.0,
            "terminated": 0,
            "truncated": 1,
            "sha256": episode.sha256(),
            "metadata": "{}",
            "arrays": json.dumps(
                {k: {"dtype": "float32", "shape": list(a.shape)} for k, a in arrays.items()}
            ),
            **{k: a.tobytes() for k, a in arrays.items()},
        }
    )
    db.close()
    walk = Store(tmp_path / "db.sqlite").episode_summaries()[0].walk  # opening applies m002
    assert walk is not None and walk.forward_m == pytest.approx(0.8, rel=1e-5) and not walk.fell


def test_the_best_evaluation_is_the_best_one_that_did_not_fall(tmp_path):
    store = Store(tmp_path / "db.sqlite")
    design = store.add_design({"a": 1.0}, "initial")
    store.add_episode(design, walking_episode("train", 2.0, 0.24))  # training never counts
    store.add_episode(design, walking_episode("eval", 0.9, 0.05))  # the best return, but it fell
    upright = store.add_episode(design, walking_episode("eval", 0.5, 0.24))
    best = store.best_evaluations()[design]
    assert best.id == upright and not best.walk.fell
    fallen_only = store.add_design({"a": 2.0}, "initial")
    store.add_episode(fallen_only, walking_episode("eval", 0.7, 0.05))
    assert store.best_evaluations()[fallen_only].walk.fell


def test_a_write_transaction_beside_another_writer_waits_instead_of_failing(project):
    """The robot loop stores an episode (a read, then writes, in one transaction) while the
    training worker writes a checkpoint from its own connection. A deferred transaction whose
    snapshot the other's commit made stale failed at once with "database is locked" (seen in a
    clean-clone run); begun IMMEDIATE, the other writer waits for it instead."""
    import threading
    import time

    errors = []

    def write_beside():
        other = Store(project.root / "coadapt.db")  # its own connection, as the worker has
        try:
            other.log_event("worker", "a checkpoint beside the trial")
        except Exception as exc:  # the failure this test is about
            errors.append(exc)
        finally:
            other.close()

    with project.store.atomic():
        project.store.designs()  # the transaction reads first
        beside = threading.Thread(target=write_beside)
        beside.start()
        time.sleep(0.3)  # the other writer commits now, unless it has to wait for us
        project.store.log_event("robot", "an episode stored")
    beside.join(timeout=15)
    assert errors == []
    assert {e["command"] for e in project.store.events()} >= {"robot", "worker"}

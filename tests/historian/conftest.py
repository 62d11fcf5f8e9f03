import itertools

import pytest
from pg_cluster import PgCluster

_names = itertools.count()


@pytest.fixture(scope="session")
def pg_cluster():
    cluster = PgCluster()
    cluster.start()
    try:
        yield cluster
    finally:
        cluster.cleanup()


@pytest.fixture
def pg_url(pg_cluster):
    """A fresh database of the session's cluster."""
    return pg_cluster.create_db(f"t{next(_names)}")

"""Test clusters never need port 8787 (Dask's dashboard) or any fixed port: with 8787 and a scheduler's usual
port held by someone else, the tests' cluster starts on free loopback ports, without a warning; and no test
starts a cluster any other way."""

from __future__ import annotations

import ast
import socket
import warnings
from pathlib import Path

import pytest

from clusters import PORTS, local_cluster

TESTS = Path(__file__).resolve().parent


def _hold(port: int):
    """A socket listening on 127.0.0.1:port, or None when the port is already taken (held by someone else)."""
    s = socket.socket()
    try:
        s.bind(("127.0.0.1", port))
    except OSError:
        s.close()
        return None
    s.listen()
    return s


def _start(**ports):
    """Start and use a one-worker cluster with 8787 and 8786 held; (scheduler port, HTTP address, warnings)."""
    distributed = pytest.importorskip("distributed")
    held = [_hold(p) for p in (8787, 8786)]
    try:
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                                          host="127.0.0.1", **ports) as cluster, \
                    distributed.Client(cluster) as client:
                assert client.submit(sum, [1, 2]).result() == 3
                http = cluster.scheduler.http_server
                got = int(cluster.scheduler_address.rsplit(":", 1)[1]), (http.address, http.port)
        return got + ([str(w.message) for w in said if "already in use" in str(w.message)],)
    finally:
        for s in held:
            if s is not None:
                s.close()


def test_a_test_cluster_needs_no_fixed_port():
    port, (host, http_port), warned = _start(**PORTS)
    assert port not in (8786, 8787) and http_port not in (8786, 8787) and host == "127.0.0.1"
    assert warned == []


def test_dasks_own_default_wants_8787():
    """Negative control: dashboard_address=None (what the tests used) still puts the HTTP server on 8787 (then
    on a random port, with a warning, since it is held)."""
    _, (_, http_port), warned = _start(dashboard_address=None)
    assert http_port != 8787 and warned and "Port 8787 is already in use" in warned[0]


def test_no_test_starts_a_cluster_directly():
    """Every LocalCluster/Scheduler of the tests goes through clusters.local_cluster (its PORTS) or is one of
    the port tests here."""
    found = []
    for path in sorted(TESTS.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name in ("LocalCluster", "Scheduler", "SpecCluster"):
                    found.append(path.name)
    assert found == ["clusters.py", "test_clusters.py"], found

"""Dask clusters for tests: loopback only, a random scheduler port, no dashboard.

The scheduler always starts an HTTP server (its routes, and the dashboard when bokeh is there),
and ``dashboard_address=None`` does not stop it: it then listens on Dask's default port 8787,
on every interface, and falls back with a warning when something else holds it (another test
run, a user's own cluster, Jupyter's Dask extension). A test must neither depend on nor disturb
what else runs on the machine, so the HTTP server gets a free loopback port and no dashboard.
Every test that starts a cluster goes through `local_cluster` (tests/test_clusters.py checks
that none calls LocalCluster directly).
"""

from __future__ import annotations

PORTS = {"scheduler_port": 0,  # a free port chosen by the OS
         "dashboard_address": "127.0.0.1:0",  # the scheduler's HTTP server: a free loopback port, not 8787
         "scheduler_kwargs": {"dashboard": False}}  # and no dashboard on it


def local_cluster(**kw):
    """A ``distributed.LocalCluster`` on 127.0.0.1 with `PORTS` (worker options as keywords)."""
    import distributed

    kw.setdefault("host", "127.0.0.1")
    return distributed.LocalCluster(**PORTS, **kw)

"""GET /healthz: the process answers, and says which version it is."""

from __future__ import annotations

from fastapi.testclient import TestClient

from asymface import __version__


def test_healthz_answers_ok_with_the_package_version(client: TestClient) -> None:
    r = client.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok", "version": __version__}

"""Shared fixtures: app and client factories, the shared real lexicon, and e2e requirements."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from asymface.api import create_app
from asymface.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
WARRINER = ROOT.parent / "shared" / "lexicons" / "warriner2013.csv"


def require_program(name: str) -> str:
    """The path of `name`, or skip; under CI (ASYMFACE_REQUIRE_E2E=1) a missing program is a failure."""
    path = shutil.which(name)
    if path is None:
        if os.environ.get("ASYMFACE_REQUIRE_E2E") == "1":
            pytest.fail(f"{name} is required in CI (.ci/run installs it) but is not on PATH")
        pytest.skip(f"{name} is not installed")
    return path


#: What apps built by tests serve: the default hosts and `testserver`, the Host TestClient sends (its
#: websocket_connect ignores base_url), named the way a deployment names its own host. Tests of the default
#: itself pass Settings(allowed_hosts="") or set ASYMFACE_ALLOWED_HOSTS themselves.
TEST_ALLOWED_HOSTS = "localhost,127.0.0.1,[::1],testserver"
_environment = pytest.MonkeyPatch()


def pytest_configure(config: pytest.Config) -> None:
    # Here, not in a fixture: some modules build their app at import (schemathesis's from_asgi).
    _environment.setenv("ASYMFACE_ALLOWED_HOSTS", TEST_ALLOWED_HOSTS)


def pytest_unconfigure(config: pytest.Config) -> None:
    _environment.undo()


@pytest.fixture
def warriner_path() -> Path:
    if not WARRINER.is_file():
        pytest.skip(f"the shared Warriner lexicon is absent ({WARRINER})")
    return WARRINER


@pytest.fixture
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings())) as c:
        yield c

"""Packaging: one version, the locks against pyproject.toml, the wheels' contents, the optional extras, pre-commit.

Offline: the locks are checked against the installed packages' metadata, the wheels are built without an index.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
import zipfile
from email.parser import Parser
from importlib.metadata import distributions
from pathlib import Path

import httpx
import pytest
import yaml
from fastapi.testclient import TestClient
from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import NormalizedName, canonicalize_name
from packaging.version import Version

from .support import ROOT

SERVICE = tomllib.loads((ROOT / "pyproject.toml").read_text())
CLIENT = tomllib.loads((ROOT / "clients" / "python" / "pyproject.toml").read_text())
VERSION = SERVICE["project"]["version"]
MAKEFILE = (ROOT / "Makefile").read_text()
#: Packages built from this repository: the locks pin their dependencies, never them (pyproject's [tool.uv]).
LOCAL = {canonicalize_name(CLIENT["project"]["name"]): CLIENT["project"]["version"]}
LICENSE = (ROOT / "LICENSE").read_text()


# -- one version -------------------------------------------------------------------------------------------


def test_every_copy_of_the_version_is_pyprojects(capsys) -> None:
    import asymface
    import asymface_client
    from asymface.api import create_app
    from asymface.cli import main
    from asymface.settings import Settings

    js = re.search(r'^export const VERSION = "([^"]+)";$', (ROOT / "clients" / "js" / "asymface.js").read_text(), re.M)
    assert js is not None, "clients/js/asymface.js no longer exports VERSION"
    copies = {
        "asymface.__version__ (installed metadata)": asymface.__version__,
        "clients/python/pyproject.toml": CLIENT["project"]["version"],
        "asymface_client.__version__ (installed metadata)": asymface_client.__version__,
        "clients/js/package.json": json.loads((ROOT / "clients" / "js" / "package.json").read_text())["version"],
        "VERSION in asymface.js": js.group(1),
        "openapi/openapi.json": json.loads((ROOT / "openapi" / "openapi.json").read_text())["info"]["version"],
    }
    health = TestClient(create_app(Settings())).get("/healthz").json()  # the tests' allowed hosts (conftest)
    copies["GET /healthz"] = health["version"]
    with pytest.raises(SystemExit):
        main(["--version"])
    copies["asymface --version"] = capsys.readouterr().out.strip().removeprefix("asymface ")

    agents = []

    def answer(request: httpx.Request) -> httpx.Response:
        agents.append(request.headers["user-agent"])
        return httpx.Response(200, json=health)

    with asymface_client.Client("http://127.0.0.1:8000", transport=httpx.MockTransport(answer)) as client:
        client.health()
    copies["the Python client's User-Agent"] = agents[0].removeprefix("asymface-client/").split(" ")[0]

    wrong = {where: v for where, v in copies.items() if v != VERSION}
    assert not wrong, f"pyproject.toml says {VERSION}; these differ (an installed one: run `make`): {wrong}"


# -- the locks ---------------------------------------------------------------------------------------------


def read_lock(name: str) -> dict[NormalizedName, tuple[str, frozenset[str]]]:
    """requirements/NAME: name -> (pinned version, hashes); every entry a bare `==` pin with its hashes."""
    pins = {}
    for line in (ROOT / "requirements" / name).read_text().replace("\\\n", " ").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        first, *options = line.split()
        req = Requirement(first)
        (spec,) = req.specifier
        assert spec.operator == "==" and not req.extras and req.marker is None, f"{name}: not a bare pin: {line}"
        assert options and all(o.startswith("--hash=sha256:") for o in options), f"{name}: {first} without hashes"
        pins[canonicalize_name(req.name)] = (spec.version, frozenset(options))
    return pins


def lock_environment() -> dict[str, str]:
    """The environment `make lock` resolves for (its --python-version, --python-platform linux on x86_64)."""
    python = re.search(r"--python-version (\d+\.\d+)\b", MAKEFILE)
    assert python and "--python-platform linux" in MAKEFILE, "make lock's target platform changed: update this"
    env = {key: str(value) for key, value in default_environment().items()}  # a TypedDict of str values
    env.update(
        python_version=python.group(1),
        python_full_version=python.group(1) + ".0",
        implementation_name="cpython",
        implementation_version=python.group(1) + ".0",
        platform_python_implementation="CPython",
        os_name="posix",
        sys_platform="linux",
        platform_system="Linux",
        platform_machine="x86_64",
    )
    return env


def closure(roots: list[str], pins: dict[NormalizedName, tuple[str, frozenset[str]]]) -> set[NormalizedName]:
    """Every package `roots` need in the lock's environment, walked through the installed metadata.

    Each requirement on the way must be pinned, at a version its range allows (pyproject's ranges first); a
    LOCAL package is not pinned but installed from the repository, and its own requirements are walked.
    """
    env = lock_environment()
    installed = {canonicalize_name(d.metadata["Name"]): d for d in distributions()}
    todo = [(Requirement(r), "", "pyproject.toml") for r in roots]
    needed: set[NormalizedName] = set()
    walked: set[tuple[NormalizedName, str]] = set()
    while todo:
        req, extra, parent = todo.pop()
        if req.marker is not None and not req.marker.evaluate({**env, "extra": extra}):
            continue
        name = canonicalize_name(req.name)
        if name in LOCAL:
            assert name not in pins, f"{name} is built from this repository: the locks must not pin it"
            version = LOCAL[name]
        else:
            assert name in pins, f"{req} (needed by {parent}) has no pin: run `make lock`"
            version = pins[name][0]
            needed.add(name)
        assert req.specifier.contains(version, prereleases=True), f"{name}=={version} breaks {req} ({parent})"
        here = installed.get(name)
        assert here is not None and Version(here.version) == Version(version), (
            f"{name}: run `make`, the venv is not the lock"
        )
        for wanted in {"", *req.extras}:
            if (name, wanted) not in walked:
                walked.add((name, wanted))
                todo.extend((Requirement(r), wanted, name) for r in here.requires or [])
    return needed


def service_roots() -> list[str]:
    """The service's dependencies and every extra's (the image and the dev lock install them all)."""
    roots = list(SERVICE["project"]["dependencies"])
    for names in SERVICE["project"]["optional-dependencies"].values():
        roots.extend(names)
    return roots


def test_dev_lock_is_pyprojects_dependencies_exactly() -> None:
    pins = read_lock("dev.lock")
    dev = SERVICE["dependency-groups"]["dev"]
    assert all(isinstance(r, str) for r in dev), "include-group entries: teach this test to follow them"
    client = list(CLIENT["project"]["dependencies"])
    for names in CLIENT["project"]["optional-dependencies"].values():
        client.extend(names)
    needed = closure(service_roots() + client + dev, pins)
    assert sorted(set(pins) - needed) == [], "stale pins in requirements/dev.lock: run `make lock`"


def test_runtime_lock_is_the_service_and_its_extras_at_dev_versions() -> None:
    pins, dev = read_lock("runtime.lock"), read_lock("dev.lock")
    needed = closure(service_roots(), pins)
    assert sorted(set(pins) - needed) == [], "stale pins in requirements/runtime.lock: run `make lock`"
    assert pins == {name: dev.get(name) for name in pins}, "runtime.lock drifted from dev.lock"


def test_extras_are_optional_and_the_lock_tool_pinned() -> None:
    required = {canonicalize_name(Requirement(r).name) for r in SERVICE["project"]["dependencies"]}
    extras = SERVICE["project"]["optional-dependencies"]
    assert {"redis", "osc"} <= set(extras) and not {"redis", "python-osc"} & required
    assert "uv" in read_lock("dev.lock") and "uv pip compile" in MAKEFILE


# -- wheels ------------------------------------------------------------------------------------------------


def build_wheel(source: Path, out: Path) -> zipfile.ZipFile:
    cmd = [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "--no-index"]
    done = subprocess.run([*cmd, "-w", str(out), str(source)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    (wheel,) = out.glob("*.whl")
    return zipfile.ZipFile(wheel)


def metadata(wheel: zipfile.ZipFile, dist: str) -> tuple[str, dict[str, list[str]]]:
    text = wheel.read(f"{dist}-{VERSION}.dist-info/METADATA").decode()
    headers = Parser().parsestr(text)
    return text, {key: headers.get_all(key) or [] for key in set(headers.keys())}


def test_service_wheel_carries_the_js_client_license_and_extras(tmp_path) -> None:
    # Built from what docker/Dockerfile copies in, so the image's `pip install .` sees the same files.
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "service", source / "service", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    shutil.copytree(  # the image installs the client too (the osc extra's)
        ROOT / "clients" / "python",
        source / "clients" / "python",
        symlinks=True,
        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"),
    )
    for copied in re.findall(r"^COPY (?!--from)(.+) \S+$", (ROOT / "docker" / "Dockerfile").read_text(), re.M):
        assert all((source / part).exists() for part in copied.split() if not part.startswith("requirements/"))

    with build_wheel(source, tmp_path / "out") as wheel:
        js = wheel.read("asymface/static/asymface.js")
        assert js == (ROOT / "service" / "asymface" / "static" / "asymface.js").read_bytes()
        assert wheel.read(f"asymface-{VERSION}.dist-info/licenses/LICENSE").decode() == LICENSE
        _, meta = metadata(wheel, "asymface")
    assert (
        meta["Version"] == [VERSION] and meta["License-Expression"] == ["MIT"] and meta["License-File"] == ["LICENSE"]
    )
    assert sorted(meta["Provides-Extra"]) == ["osc", "redis"]
    assert meta["Classifier"] == SERVICE["project"]["classifiers"]
    optional = [r for r in meta["Requires-Dist"] if Requirement(r).name in ("redis", "python-osc", "asymface-client")]
    assert sorted(optional) == [
        'asymface-client[stream]>=0.1; extra == "osc"',
        'python-osc>=1.8; extra == "osc"',
        'redis>=5; extra == "redis"',
    ]


def test_client_wheel_carries_the_license_and_version(tmp_path) -> None:
    shutil.copy(ROOT / "LICENSE", tmp_path / "LICENSE")  # clients/python/LICENSE links to it
    source = tmp_path / "clients" / "python"
    shutil.copytree(
        ROOT / "clients" / "python", source, symlinks=True, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info")
    )
    assert (source / "LICENSE").is_symlink() and (source / "LICENSE").read_text() == LICENSE
    with build_wheel(source, tmp_path / "out") as wheel:
        assert wheel.read(f"asymface_client-{VERSION}.dist-info/licenses/LICENSE").decode() == LICENSE
        _, meta = metadata(wheel, "asymface_client")
    assert meta["Version"] == [VERSION] and meta["License-Expression"] == ["MIT"]
    assert meta["Classifier"] == CLIENT["project"]["classifiers"]


def test_license_is_mit_by_the_asymface_authors() -> None:
    assert LICENSE.startswith("MIT License\n\nCopyright (c) 2026 the asymface authors\n")
    assert SERVICE["project"]["license"] == CLIENT["project"]["license"] == "MIT"
    assert SERVICE["project"]["license-files"] == CLIENT["project"]["license-files"] == ["LICENSE"]


# -- the optional extras -----------------------------------------------------------------------------------

# Run with redis and python-osc unimportable, as in an install without the extras.
WITHOUT_EXTRAS = "import sys; sys.modules['redis'] = sys.modules['pythonosc'] = None\n"


def run_without_extras(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", WITHOUT_EXTRAS + code],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "", "ASYMFACE_PORT": "0", **env},
    )


def test_the_memory_hub_serves_without_the_extras() -> None:
    done = run_without_extras(
        "from fastapi.testclient import TestClient\n"
        "from asymface.api import create_app\n"
        "from asymface.settings import Settings\n"
        "app = create_app(Settings(allowed_hosts='testserver'))\n"
        "print(TestClient(app).get('/v1/face?left=happy').status_code)\n"
    )
    assert done.returncode == 0 and done.stdout.strip() == "200", done.stderr


def test_a_redis_hub_without_the_redis_extra_stops_with_one_line_naming_it() -> None:
    done = run_without_extras(
        "from asymface.cli import main\nsys.exit(main(['serve']))\n", ASYMFACE_REDIS_URL="redis://127.0.0.1:9"
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.splitlines() == [
        "asymface: ASYMFACE_REDIS_URL is set but the redis package is missing: pip install 'asymface[redis]'"
    ]


# -- pre-commit --------------------------------------------------------------------------------------------


def test_pre_commit_runs_make_checks_commands() -> None:
    config_path = ROOT / ".pre-commit-config.yaml"
    config = yaml.safe_load(config_path.read_text())
    (repo,) = config["repos"]
    assert repo["repo"] == "local", "only local hooks: pre-commit must download nothing"
    hooks = repo["hooks"]
    assert all(h["language"] == "system" and h["pass_filenames"] is False and h["always_run"] for h in hooks)
    recipe = re.search(r"^check: .*\n((?:\t.*\n)+)", MAKEFILE, re.M)
    assert recipe is not None
    commands = [line.strip().replace("$(BIN)", ".venv/bin") for line in recipe.group(1).splitlines()]
    entries = [shlex.join(shlex.split(h["entry"]) + h.get("args", [])) for h in hooks]
    assert entries == commands, "make check changed: make .pre-commit-config.yaml's hooks its commands again"
    pre_commit = Path(sys.executable).parent / "pre-commit"
    done = subprocess.run(
        [str(pre_commit), "validate-config", str(config_path)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stdout + done.stderr

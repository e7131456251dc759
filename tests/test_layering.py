"""The import direction core <- stream <- hub <- api holds: the layers below api load no web framework, and only
the VMC bridge uses the Python client."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

FORBIDDEN = ("fastapi", "starlette", "pydantic", "asyncio", "uvicorn", "redis", "websockets")
#: The hub is asyncio and a store (redis, in hub.redis), but no web framework and no wire schemas.
HUB_FORBIDDEN = ("fastapi", "starlette", "pydantic", "uvicorn", "websockets")


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [("asymface.core", FORBIDDEN), ("asymface.stream", FORBIDDEN), ("asymface.hub", HUB_FORBIDDEN)],
)
def test_pure_layers_import_no_framework(package: str, forbidden: tuple[str, ...]) -> None:
    code = (
        "import importlib, pkgutil, sys\n"
        f"pkg = importlib.import_module({package!r})\n"
        "for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = sorted(n for n in {forbidden!r} if n in sys.modules)\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "", f"{package} pulled in {out.stdout.strip()}"


#: What only `asymface vmc` uses, imported inside vmc.py's functions when the bridge runs: the Python client
#: (whose stream the bridge reads) and python-osc. The service and its CLI load neither; the builder needs neither.
BRIDGE_ONLY = ("asymface_client", "pythonosc")


def test_only_the_vmc_bridge_imports_the_python_client_and_only_when_it_runs() -> None:
    service = Path(__file__).resolve().parents[1] / "service" / "asymface"
    importers = sorted(
        str(path.relative_to(service))
        for path in service.rglob("*.py")
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Import | ast.ImportFrom)
        and any(
            name.split(".")[0] == "asymface_client"
            for name in ([a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""])
        )
    )
    assert set(importers) == {"vmc.py"}, importers
    code = (
        "import importlib, pkgutil, sys\n"
        "import asymface\n"
        "for m in pkgutil.walk_packages(asymface.__path__, 'asymface.'):\n"
        "    if m.name != 'asymface.__main__':\n"
        "        importlib.import_module(m.name)\n"
        f"print(','.join(sorted(n for n in {BRIDGE_ONLY!r} if n in sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "", f"importing the service pulled in {out.stdout.strip()}"

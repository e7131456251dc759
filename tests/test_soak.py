"""bench/soak.py --short end to end: a row for every attack, and the attacks' outcomes that are not timings.

Gaps and durations are the harness's to print and never a test's to judge (STYLE.md): nothing here reads them.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from typing import Any

import pytest

from .support import ROOT, require_program

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

# The table's first column for each attack of --short, in order (bench/soak.py `attacks`).
LABELS = (
    "render, maximal",
    "render, 4 at once",
    "subscribe 20,000 ids",
    "binary 20,000 moving",
    "3 non-readers x 5,000",
    "20 silent sockets",
    "fuzz",
    "redis kill -9, no AOF",
    "redis kill -9, AOF",
)
REDIS = LABELS[-2:]


@pytest.fixture(scope="module")
def soak(tmp_path_factory: pytest.TempPathFactory) -> tuple[subprocess.CompletedProcess[str], dict[str, Any]]:
    rows = tmp_path_factory.mktemp("soak") / "rows.json"
    argv = [sys.executable, str(ROOT / "bench" / "soak.py"), "--short", "--json", str(rows)]
    run = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=240)
    by_label = {row["label"]: row for row in json.loads(rows.read_text())} if rows.exists() else {}
    return run, by_label


def test_short_soak_exits_0_with_one_table_row_per_attack(soak: Any) -> None:
    run, rows = soak
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    table = [line for line in run.stdout.splitlines() if line.startswith("| ")]
    assert [line.split("|")[1].strip() for line in table[1:]] == list(LABELS)
    assert set(rows) == set(LABELS)
    summary = re.search(r"^soak: (\d+) passed, (\d+) failed", run.stdout, re.M)
    assert summary is not None, run.stdout[-3000:]
    passed, failed, *_ = map(int, summary.groups())
    skipped = sum(rows[label]["verdict"] == "SKIP" for label in LABELS)
    assert passed + failed + skipped == len(LABELS)
    assert all(rows[label]["verdict"] != "ERROR" for label in LABELS)
    assert not [label for label in LABELS if rows[label]["facts"].get("server_down")]  # no attack takes it down


@pytest.mark.parametrize("label", ["render, maximal", "render, 4 at once"])
def test_renders_answer_200_or_503_and_never_drop_the_connection(soak: Any, label: str) -> None:
    facts = soak[1][label]["facts"]
    assert set(facts["statuses"]) <= {"200", "503"}, facts["statuses"]
    assert facts["statuses"].get("200", 0) >= 1  # a queue that only ever answers busy is broken
    assert facts["dropped"] == []
    assert len(facts["shas"]) == 1 and len(facts["bytes"]) == 1  # the same flow bakes the same bytes


def test_a_large_moving_binary_subscriber_gets_frames_and_stays_open(soak: Any) -> None:
    facts = soak[1]["binary 20,000 moving"]["facts"]
    assert facts["ids"] == 20_000 and facts["frames"] > 0 and facts["close"] is None
    assert facts["frame_mb"] == pytest.approx((24 + 100 * 20_000) / 1e6)  # every avatar, every frame


def test_fuzz_closes_nothing_with_1011_and_logs_no_traceback(soak: Any) -> None:
    facts = soak[1]["fuzz"]["facts"]
    assert facts["sent"] > 0
    assert facts["close_1011"] == 0, facts["closes"]
    assert facts["tracebacks"] == 0


@pytest.mark.parametrize("label", REDIS)
def test_redis_restart_is_survived(soak: Any, label: str) -> None:
    require_program("redis-server")  # without it the harness skips these rows, and says so in them
    row = soak[1][label]
    assert row["verdict"] in ("PASS", "FAIL"), row["notes"]
    facts = row["facts"]
    assert "degraded" in facts["readyz"] and facts["readyz"][-1] == "ready"
    assert facts["puts"][-1] == "200"

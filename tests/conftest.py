"""Suite-wide guard: tests never write into the checkout (they use tmp_path). A run folder or
recording left in the checkout's `runs/` by any test fails the session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _runs() -> set[str]:
    runs = ROOT / "runs"
    return {p.name for p in runs.iterdir()} if runs.is_dir() else set()


@pytest.fixture(scope="session", autouse=True)
def _no_writes_into_the_checkout() -> Iterator[None]:
    before = _runs()
    yield
    new = sorted(_runs() - before)
    assert not new, f"tests wrote into the checkout: {ROOT / 'runs'}: {new}"


@pytest.fixture(autouse=True)
def _state_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """esm's per-user state (the MAVLink rig's custody records, `esm.rigs.mavlink.custody`) in a
    folder of each test's own, inherited by the processes it starts: never the user's, and a
    record one test leaves behind never refuses another test's vehicle on a reused port."""
    folder = tmp_path_factory.mktemp("state")
    monkeypatch.setenv("ESM_STATE_DIR", str(folder))
    return folder

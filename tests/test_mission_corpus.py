"""Every file of the invalid corpus gives exactly the errors in its `# expect:` header; every
shipped mission and the valid corpus load."""

from __future__ import annotations

from pathlib import Path

import pytest

from esm.cli import main
from esm.errors import EsmError
from esm.mission.load import load_mission

HERE = Path(__file__).parent / "missions"
ROOT = Path(__file__).parent.parent
INVALID = sorted(HERE.glob("invalid_*.yaml"))
SHIPPED = [*sorted((ROOT / "missions").glob("*.yaml")), ROOT / "missions/library/paper.yaml"]


def expected_lines(path: Path) -> list[str]:
    return [line.removeprefix("# expect: ").replace("{dir}", str(HERE))
            for line in path.read_text().splitlines() if line.startswith("# expect: ")]


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_invalid_mission_reports_exact_errors(path: Path) -> None:
    with pytest.raises(EsmError) as info:
        load_mission(path)
    assert str(info.value).splitlines() == expected_lines(path)


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_check_command_exits_2_without_traceback(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.splitlines() == expected_lines(path)


@pytest.mark.parametrize("path", [*SHIPPED, HERE / "base.yaml"], ids=lambda p: p.stem)
def test_valid_mission_loads(path: Path) -> None:
    loaded = load_mission(path)
    assert loaded.trees


def test_python_tag_never_runs() -> None:
    marker = Path("/tmp/esm-pwned")
    marker.unlink(missing_ok=True)
    for name in ("invalid_python_tag.yaml", "invalid_guard_code.yaml"):
        with pytest.raises(EsmError):
            load_mission(HERE / name)
    assert not marker.exists()


def test_tse_mission_has_two_stages_with_their_tethers() -> None:
    loaded = load_mission(ROOT / "missions/tse.yaml")
    stages = loaded.mission.experiment.stages
    assert [(s.name, s.tether, s.waypoints, s.until.value) for s in stages] == [
        ("stage1", "short", "ose", "first_success"), ("stage2", "long", "tse", "all_successful")]
    assert stages[1].reseed is not None and stages[1].reseed.noise == pytest.approx(0.25)
    assert loaded.mission.tethers["long"].length == pytest.approx(0.62)
    assert [p for p in loaded.tree("stage2").states if "leg" in p][-1] == "flight/legs/leg6"


def test_ose_waypoints_are_the_papers_table_in_si() -> None:
    loaded = load_mission(ROOT / "missions/ose.yaml")
    rows = loaded.tree().waypoints
    assert len(rows) == 6
    assert rows[1] == pytest.approx((0.06, -0.06, 0.20, -5 * 3.141592653589793 / 180))


def test_extends_keeps_locations_of_each_file() -> None:
    loaded = load_mission(ROOT / "missions/tse.yaml")
    assert loaded.source.where(("experiment", "stages", 1)).path.endswith("missions/tse.yaml")
    assert loaded.source.where(("criteria", "roll_angle")).path.endswith("library/paper.yaml")

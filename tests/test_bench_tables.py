"""benchmarks/tables.py: benchmarks/README.md and the README's results region are what the results give.

The freshness checks read the repository's files; every test that changes something works on a
copy of benchmarks/results in a temporary folder.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tables = _load("bench_tables", BENCH / "tables.py")
machine = _load("bench_machine", BENCH / "machine.py")

REGENERATE = "run `python benchmarks/tables.py` and commit the result"


def test_benchmarks_readme_is_what_the_results_give():
    wanted = tables.generate(tables.RESULTS, tables.BENCH_README, tables.README)
    assert tables.BENCH_README.read_text(encoding="utf-8") == wanted[tables.BENCH_README], REGENERATE


def test_readme_results_region_is_what_the_results_give():
    text = tables.README.read_text(encoding="utf-8")
    if tables.START not in text:
        pytest.skip(f"README.md has no {tables.START} region yet")
    wanted = tables.generate(tables.RESULTS, tables.BENCH_README, tables.README)
    assert text == wanted[tables.README], REGENERATE


def test_every_result_has_a_commit_and_a_date():
    for name, r in tables.load_results(tables.RESULTS).items():
        m = r.get("machine") if isinstance(r.get("machine"), dict) else {}
        assert r.get("commit"), f"{name}.json has no commit"
        assert m.get("date") or r.get("date"), f"{name}.json has no date"


@pytest.fixture
def fresh(tmp_path):
    """A copy of the results, a generated benchmarks README and a README with the markers, all fresh."""
    results = tmp_path / "results"
    shutil.copytree(tables.RESULTS, results, ignore=shutil.ignore_patterns("*.png"))
    readme = tmp_path / "README.md"
    readme.write_text(f"# artuga\n\nIntro.\n\n{tables.START}\nnot yet generated\n{tables.END}\n\n## After\n")
    paths = {"results": results, "bench": tmp_path / "bench_README.md", "readme": readme}
    assert run(paths) == (0, "")
    assert run(paths, "--check") == (0, "")
    return paths


def run(paths: dict[str, Path], *extra: str) -> tuple[int, str]:
    """tables.main on the copy; (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = tables.main(["--results", str(paths["results"]), "--bench-readme", str(paths["bench"]),
                            "--readme", str(paths["readme"]), *extra])
    return code, err.getvalue()


def _edit(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2) + "\n")


def test_check_fails_when_a_headline_figure_changes_until_regenerated(fresh):
    def worse_all_ap50(r):
        next(x for x in r["table2"] if x["condition"] == "All")["ap50_mean"] = 0.5

    _edit(fresh["results"] / "robustness.json", worse_all_ap50)
    code, err = run(fresh, "--check")
    assert code == 1
    assert err.count("\n") == 1 and "out of date" in err
    assert str(fresh["bench"]) in err and str(fresh["readme"]) in err
    assert run(fresh) == (0, "")
    assert run(fresh, "--check") == (0, "")
    region = fresh["readme"].read_text().split(tables.START)[1].split(tables.END)[0]
    assert "| All | 1.00 (1.00) [1.00] | 1.00 (1.00) | 1.00 (0.99) [1.00] | 1.00 (0.99) [1.00] | 0.50 (0.99) [0.90]" \
        in region
    assert fresh["readme"].read_text().endswith(f"{tables.END}\n\n## After\n")


def test_check_fails_when_any_result_changes(fresh):
    _edit(fresh["results"] / "synth.json", lambda r: r["runs"][1].update(seconds=99.99))
    code, err = run(fresh, "--check")
    assert code == 1 and str(fresh["bench"]) in err and str(fresh["readme"]) not in err
    run(fresh)
    assert "| 2 | 914 | 100.0 |" in fresh["bench"].read_text()


def test_a_new_result_file_is_listed(fresh):
    (fresh["results"] / "new_bench.json").write_text(json.dumps({"x": 1, "commit": "abc1234",
                                                                 "date": "2026-12-21 10:00 UTC"}))
    assert run(fresh, "--check")[0] == 1
    run(fresh)
    assert "[new_bench.json](results/new_bench.json): measured on CPU not recorded, 2026-12-21 10:00 UTC, " \
           "commit abc1234" in fresh["bench"].read_text()


def test_readme_without_markers_is_left_alone(fresh):
    fresh["readme"].write_text("# artuga\n\nNo generated region here.\n")
    _edit(fresh["results"] / "robustness.json", lambda r: r["table2"][0].update(tpr_mean=0.1))
    run(fresh)
    assert fresh["readme"].read_text() == "# artuga\n\nNo generated region here.\n"


@pytest.mark.parametrize("bad, message", [
    ("{not json", "robustness.json: not valid JSON"),
    ("[1, 2]", "robustness.json: not a JSON object"),
    ('{"table2": []}', "robustness.json: missing field"),
])
def test_bad_result_is_one_line_naming_the_file(fresh, bad, message):
    (fresh["results"] / "robustness.json").write_text(bad)
    code, err = run(fresh, "--check")
    assert code == 1 and err.count("\n") == 1 and message in err and "Traceback" not in err


def test_unbalanced_markers_are_refused(fresh):
    fresh["readme"].write_text(f"# artuga\n\n{tables.START}\n")
    code, err = run(fresh)
    assert code == 1 and "README.md: needs exactly one" in err


def test_bad_usage_exits_2_with_one_line(fresh):
    code, err = run(fresh, "--no-such-option")
    assert code == 2 and err.count("\n") == 1


@pytest.mark.slow
def test_check_command_exit_codes(fresh):
    cmd = [sys.executable, str(BENCH / "tables.py"), "--results", str(fresh["results"]),
           "--bench-readme", str(fresh["bench"]), "--readme", str(fresh["readme"]), "--check"]
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0
    fresh["bench"].write_text(fresh["bench"].read_text().replace("91.1", "90.0"))
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 1 and res.stderr.count("\n") == 1 and "out of date" in res.stderr


@pytest.mark.slow
def test_write_result_records_the_commit(tmp_path, monkeypatch):
    monkeypatch.setattr(machine, "RESULTS", tmp_path)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()
    path = machine.write_result("demo", {"value": 1, "machine": {"date": "2026-12-21 10:00 UTC"}})
    data = json.loads(path.read_text())
    assert data["value"] == 1 and data["commit"] in (head, f"{head}-dirty") and "date" not in data
    path = machine.write_result("undated", {"value": 2})
    assert json.loads(path.read_text())["date"].endswith(" UTC")


def _loop_row(condition: str, on: float | None, off: float | None) -> dict:
    def half(rate):
        return None if rate is None else {"condition": condition, "success_rate": rate, "mean_deviation_m": 0.1,
                                          "p95_deviation_m": 0.2, "lost": 0, "bridged_share": 0.0, "frame_tpr": 1.0}
    return {"condition": condition, "filter": half(on), "no_filter": half(off), "seconds": 1.0}


@pytest.mark.parametrize("flights, shown", [(30, True), (2, False)])
def test_the_results_table_gains_the_closed_loop_column(fresh, flights, shown):
    """With a closed-loop run of enough flights, each Table II/III row shows its landing success (filter /
    none); a row not flown (yet) shows '-'; a run of a few flights gives no column."""
    loop = {"machine": {"cpu": "AMD EPYC", "cores": 2, "date": "2026-12-21 19:00 UTC"}, "commit": "abc1234",
            "test_seed": 1, "flights": [flights, 3], "start_z_m": [3.0, 8.0], "bridge": 3, "policy": "p",
            "detectors": [{"checkpoint": "/w/best.pt", "flights": flights, "rows": [
                              _loop_row("LiDAR", 1.0, 0.9), _loop_row("Fog [90%,100%]", 0.97, None)]},
                          {"checkpoint": "/w/other.pt", "flights": 3, "rows": [_loop_row("LiDAR", 0.0, 0.0)]}],
            "complete": False}
    (fresh["results"] / "closed_loop.json").write_text(json.dumps(loop))
    assert run(fresh) == (0, "")
    region = fresh["readme"].read_text().split(tables.START)[1].split(tables.END)[0]
    lines = region.splitlines()
    if not shown:
        assert "Landing in the loop" not in region
        return
    assert sum(line.endswith("| Landing in the loop |") for line in lines) == 2
    assert next(x for x in lines if x.startswith("| LiDAR |")).endswith("| 100 % / 90 % |")
    assert next(x for x in lines if x.startswith("| Fog [90%,100%] |")).endswith("| 97 % / - |")
    assert next(x for x in lines if x.startswith("| Thermal |")).endswith("| - |")
    assert "30 flights from 3-8 m with one detector, `best.pt`" in region and "commit abc1234" in region

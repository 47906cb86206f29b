"""The pipeline's land_conditions stage (docs/pipeline.md): the detector in the loop under the
conditions of `artuga eval`, its options and their errors. The stage itself runs in .ci/run's
Quick start (one flight under Thermal alone); `land sim --conditions` is tested in
test_land_conditions.py."""

from __future__ import annotations

from pathlib import Path

from artuga.pipeline import PipelineConfig
from artuga.pipeline_stages import stage_table


def land_conditions():
    return next(s for s in stage_table() if s.name == "land_conditions")


def test_the_stage_flies_the_configured_rows():
    stage = land_conditions()
    cfg = PipelineConfig(lander_conditions="Thermal,Night", lander_condition_trials=2)
    argv = stage.argv(cfg, Path("out"))
    assert argv[:2] == ["land", "sim"] and argv[argv.index("--conditions") + 1] == "Thermal,Night"
    assert argv[argv.index("--trials") + 1] == "2" and argv[argv.index("--detector") + 1] == "out/run/best.pt"
    assert argv[argv.index("--out") + 1] == "out/land_conditions" and stage.outputs == ("land_conditions",)
    assert stage.enabled(cfg) and stage.needs == ("lander", "train")
    assert PipelineConfig().lander_conditions == "all" and PipelineConfig().lander_condition_trials == 1


def test_the_stage_is_off_without_flights_or_perception():
    assert not land_conditions().enabled(PipelineConfig(lander_condition_trials=0))
    assert not land_conditions().enabled(PipelineConfig(lander_perception_trials=0))


def test_bad_rows_and_counts_are_refused_before_anything_runs(cli, tmp_path):
    out = tmp_path / "o"
    code, _, err = cli("pipeline", "--out", out, "--conditions", "Fog [10%,50%],rain")
    assert code == 2 and "--conditions: unknown condition group or name 'rain'" in err and "Traceback" not in err
    code, _, err = cli("pipeline", "--out", out, "--condition-trials", "-1")
    assert code == 2 and "--condition-trials" in err
    bad = tmp_path / "bad.yaml"
    for text, key in (("lander_conditions: Thermal,rain\n", "'rain'"), ("lander_conditions: 3\n", "a text"),
                      ("lander_condition_trials: -2\n", "lander_condition_trials")):
        bad.write_text(text)
        code, _, err = cli("pipeline", bad, "--out", out)
        assert code == 1 and key in err and str(bad) in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()

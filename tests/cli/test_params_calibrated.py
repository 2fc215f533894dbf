"""``skeleton params`` marks a scene's calibrated values with what they were calibrated to and
their source range; a [calibrated] entry must name a field the scene sets."""

from __future__ import annotations

import json

from skeleton_exudyn.cli.main import main


def test_calibrated_values_are_marked(capsys, scenes_dir):
    assert main(["params", str(scenes_dir / "park_city_autopilot.toml"), "--json"]) == 0
    rows = {e["name"]: e for e in json.loads(capsys.readouterr().out)["parameters"]}
    mark = rows["sled.cd"]["set"]
    assert mark.startswith("calibrated to Park City") and mark.endswith("source range [0.43, 0.64]")
    assert rows["sled.runner_law"]["value"] == "blade"
    assert rows["sled.mu_speed_exponent"]["set"] == "default"  # not calibrated
    # the thesis scene keeps the thesis law and nothing calibrated
    assert main(["params", str(scenes_dir / "park_city.toml"), "--json"]) == 0
    rows = {e["name"]: e for e in json.loads(capsys.readouterr().out)["parameters"]}
    assert rows["sled.runner_law"]["value"] == "thesis"
    assert not any(str(e["set"]).startswith("calibrated") for e in rows.values())


def test_calibrated_entry_must_be_a_field_the_scene_sets(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        "[scene]\ntrack = 'park_city'\n[sled]\ncd = 0.5\n[calibrated]\n'sled.mu_front' = 'a race'\n"
    )
    assert main(["params", str(bad), "--json"]) == 2
    err = json.loads(capsys.readouterr().out)["error"]
    assert "calibrated.sled.mu_front" in err and str(bad) in err
    bad.write_text("[scene]\ntrack = 'park_city'\n[sled]\ncd = 0.5\n[calibrated]\n'sled.cd' = 3\n")
    assert main(["params", str(bad), "--json"]) == 2
    assert "calibrated.sled.cd" in json.loads(capsys.readouterr().out)["error"]

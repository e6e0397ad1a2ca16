"""Configuration files: the shipped ones, and every validation rule through the CLI."""
import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.cli import cli
from auvplan.config.errors import ConfigError
from auvplan.config.loader import PAPER_VEHICLE, builtin_vehicle, load_mission, load_vehicle

GOOD_VEHICLE = yaml.safe_load((CONFIGS / "paper_auv.yaml").read_text())


def test_configs_equal_builtin_paper_vehicle_and_mission():
    assert load_vehicle(CONFIGS / "paper_auv.yaml") == builtin_vehicle("paper-auv")
    from_file = load_mission(CONFIGS / "paper_mission.yaml")
    builtin = load_mission()
    assert from_file == builtin
    np.testing.assert_array_equal(builtin.final_state, [5, 3] + [0] * 10)
    assert builtin.vehicle.buoyancy - builtin.vehicle.weight == pytest.approx(38.0)


def test_every_shipped_config_loads():
    missions = [p for p in CONFIGS.glob("*.yaml") if "vehicle" in yaml.safe_load(p.read_text())]
    assert len(missions) >= 2
    for path in missions:
        load_mission(path)


def test_resolved_mission_round_trips(tmp_path):
    mission = load_mission(CONFIGS / "survey_dive_turn.yaml")
    path = tmp_path / "resolved.yaml"
    path.write_text(mission.to_yaml())
    again = load_mission(path)
    assert again == mission


def _write(tmp_path, vehicle=None, mission=None, raw_vehicle=None, raw_mission=None):
    vpath = tmp_path / "veh.yaml"
    if raw_vehicle is not None:
        vpath.write_text(raw_vehicle)
    else:
        vpath.write_text(yaml.safe_dump(vehicle if vehicle is not None else GOOD_VEHICLE))
    mpath = tmp_path / "mis.yaml"
    if raw_mission is not None:
        mpath.write_text(raw_mission)
    else:
        base = {"vehicle": "veh.yaml", "final_state": {"x": 5, "y": 3}}
        base.update(mission or {})
        mpath.write_text(yaml.safe_dump(base))
    return vpath, mpath


def vehicle_with(**changes):
    v = dict(GOOD_VEHICLE)
    for k, val in changes.items():
        if val is None:
            v.pop(k, None)
        else:
            v[k] = val
    return v


# (id, vehicle mapping or None, mission changes or None, file named, key named)
CASES = [
    ("unknown-key", vehicle_with(masss=1.0), None, "veh.yaml", "masss"),
    ("missing-key", vehicle_with(mass=None), None, "veh.yaml", "mass"),
    ("wrong-type", vehicle_with(mass="heavy"), None, "veh.yaml", "mass"),
    ("bool-not-number", vehicle_with(mass=True), None, "veh.yaml", "mass"),
    ("wrong-length", vehicle_with(added_mass=[0, 0, 0]), None, "veh.yaml", "added_mass"),
    ("nan", vehicle_with(gravity=float("nan")), None, "veh.yaml", "gravity"),
    ("inf", vehicle_with(damping_linear=[0, 0, 0, -50, -50, float("inf")]), None, "veh.yaml",
     "damping_linear.5"),
    ("zero-mass", vehicle_with(mass=0), None, "veh.yaml", "mass"),
    ("negative-mass", vehicle_with(mass=-3), None, "veh.yaml", "mass"),
    ("inertia-not-symmetric", vehicle_with(inertia=[[6.8, 1, 0], [0, 7.2, 0], [0, 0, 9.1]]),
     None, "veh.yaml", "inertia"),
    ("inertia-indefinite", vehicle_with(inertia=[[6.8, 0, 0], [0, -7.2, 0], [0, 0, 9.1]]),
     None, "veh.yaml", "inertia"),
    ("mass-matrix-indefinite", vehicle_with(added_mass=[200, 0, 0, 0, 0, 0]), None,
     "veh.yaml", "added_mass"),
    ("thrust-box-empty", vehicle_with(thrust_max=[20, 20, -20, 5, 5, 5]), None, "veh.yaml",
     "thrust_max.2"),
    ("both-buoyancies", vehicle_with(buoyancy=1200.0), None, "veh.yaml", "net_buoyancy"),
    ("no-buoyancy", vehicle_with(net_buoyancy=None), None, "veh.yaml", "buoyancy"),
    ("final-pitch-singular", None, {"final_state": {"x": 5, "theta": math.pi / 2}},
     "mis.yaml", "final_state.theta"),
    ("initial-pitch-singular", None, {"initial_state": {"theta": -math.pi / 2}}, "mis.yaml",
     "initial_state.theta"),
    ("unknown-state", None, {"final_state": {"X": 5}}, "mis.yaml", "final_state.X"),
    ("missing-final-state", None, {"final_state": None}, "mis.yaml", "final_state"),
    ("unknown-mission-key", None, {"nlpp": {}}, "mis.yaml", "nlpp"),
    ("vehicle-missing", None, {"vehicle": "nowhere.yaml"}, "mis.yaml", "vehicle"),
    ("bad-nlp-setting", None, {"nlp": {"nodes": 1}}, "mis.yaml", "nlp.nodes"),
    ("bad-stpp-setting", None, {"stpp": {"switches": "three"}}, "mis.yaml", "stpp.switches"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_validation_rule_through_cli(tmp_path, monkeypatch, case):
    name, vehicle, mission, file, key = case
    if mission and mission.get("final_state", 1) is None:
        _, mpath = _write(tmp_path, raw_mission="vehicle: veh.yaml\n")
    else:
        _, mpath = _write(tmp_path, vehicle, mission)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, ["nlp", str(mpath)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("auvplan: ") and file in lines[0] and key in lines[0]
    assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mis.yaml", "veh.yaml"]


def test_message_gives_the_line(tmp_path):
    text = (CONFIGS / "paper_auv.yaml").read_text().replace("mass: 120.9091", "mass: -1")
    vpath, mpath = _write(tmp_path, raw_vehicle=text)
    expected_line = next(i for i, l in enumerate(text.splitlines(), 1) if l.startswith("mass:"))
    with pytest.raises(ConfigError) as info:
        load_mission(mpath)
    assert str(info.value).startswith(f"{vpath}:{expected_line}: mass: must be positive")


def test_misspelled_key_suggests_the_right_one(tmp_path):
    _, mpath = _write(tmp_path, vehicle_with(dampng_linear=[0] * 6, damping_linear=None))
    with pytest.raises(ConfigError, match="did you mean 'damping_linear'"):
        load_mission(mpath)


def test_a_key_named_in_other_words_suggests_the_one_of_the_same_first_word(tmp_path):
    """``state_limits`` for ``state_bounds`` (a new user's guess): too far
    apart for the spelling match, the same first word; a key without one gets none.
    """
    path = tmp_path / "m.yaml"
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5}\nstate_limits: {z: [0, 3]}\n")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert str(info.value) == (f"{path}:3: state_limits: unknown key "
                               "(did you mean 'state_bounds'?)")
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5}\nlimits: {z: [0, 3]}\n")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert str(info.value) == f"{path}:3: limits: unknown key"


@pytest.mark.parametrize("text,problem", [
    ("mass: [1, 2\n", "YAML syntax error"),
    ("mass: 1\nmass: 2\n", "duplicate key"),
    ("a: &x [1]\nb: *x\n", "aliases"),
    ("mass: !!python/object:os.system ls\n", "tag"),
    ("", "empty"),
    ("- 1\n- 2\n", "mapping"),
])
def test_yaml_level_problems(tmp_path, text, problem):
    _, mpath = _write(tmp_path, raw_vehicle=text)
    with pytest.raises(ConfigError, match=problem):
        load_mission(mpath)


def test_inline_vehicle_and_builtin_name(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"vehicle": dict(PAPER_VEHICLE), "final_state": {"x": 1}}))
    assert load_mission(path).vehicle == builtin_vehicle("paper-auv")
    path.write_text(yaml.safe_dump({"vehicle": "paper-auv", "final_state": {"x": 1}}))
    assert load_mission(path).vehicle == builtin_vehicle("paper-auv")
    assert load_mission(path).name == "m"


def test_cli_validates_before_reporting_unavailable(tmp_path):
    result = CliRunner().invoke(cli, ["validate", str(CONFIGS / "paper_mission.yaml")])
    assert result.exit_code == 0
    assert yaml.safe_load(result.output)["vehicle"]["name"] == "paper-auv"

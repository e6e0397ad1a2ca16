"""The JSON Schemas of vehicle and mission files (auvplan/config/schema.py): every shipped
config validates, the committed schema files are what `auvplan schema` prints, the key
lists agree with the validator's, and bad files are rejected by both.
"""
import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.cli import cli
from auvplan.config import loader as c
from auvplan.config.errors import ConfigError
from auvplan.config.schema import mission_schema, schema_text, vehicle_schema

jsonschema = pytest.importorskip("jsonschema")

VEHICLES = [CONFIGS / "paper_auv.yaml", CONFIGS / "survey_auv.yaml"]
MISSIONS = [CONFIGS / "paper_mission.yaml", CONFIGS / "survey_dive_turn.yaml",
            *sorted((CONFIGS / "suite").glob("*.yaml"))]


def _validator(schema):
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)                  # the schema itself is valid
    return cls(schema)


@pytest.mark.parametrize("path", VEHICLES + MISSIONS, ids=lambda p: p.name)
def test_every_shipped_config_validates_and_names_its_schema(path):
    kind = "vehicle" if path in VEHICLES else "mission"
    schema = vehicle_schema() if kind == "vehicle" else mission_schema()
    _validator(schema).validate(yaml.safe_load(path.read_text()))
    first = path.read_text().splitlines()[0]
    assert first.startswith("# yaml-language-server: $schema=")
    target = (path.parent / first.split("$schema=")[1]).resolve()
    assert target.name == f"{kind}.schema.json" and target.exists()


@pytest.mark.parametrize("kind", ["vehicle", "mission"])
def test_committed_schema_files_are_what_the_command_prints(kind):
    res = CliRunner().invoke(cli, ["schema", kind])
    assert res.exit_code == 0
    assert res.stdout == schema_text(kind)
    assert (CONFIGS / "schema" / f"{kind}.schema.json").read_text() == res.stdout
    assert json.loads(res.stdout)["title"] == f"auvplan {kind}"


def test_schema_keys_are_the_declarations():
    """The schemas are generated from auvplan.config.settings: every declared key is there,
    with the declared range (nlp.nodes: 2..100000, declared once).
    """
    from auvplan.config import settings

    assert set(vehicle_schema()["properties"]) == set(settings.VehicleFile.model_fields)
    m = mission_schema()
    assert set(m["properties"]) == set(settings.MissionFile.model_fields)
    assert set(m["$defs"]["State"]["properties"]) == set(c.STATE_NAMES)
    nodes = m["$defs"]["NlpSettings"]["properties"]["nodes"]["anyOf"][0]
    assert (nodes["minimum"], nodes["maximum"]) == settings.field_range("nlp", "nodes")[:2]
    assert set(m["$defs"]["StppSettings"]["properties"]) == set(c.StppSettings.model_fields)


def test_reference_page_is_generated():
    """docs/configuration.md is what `auvplan schema reference` prints, and names every
    key of every section.
    """
    from auvplan.config import settings

    res = CliRunner().invoke(cli, ["schema", "reference"])
    assert res.exit_code == 0
    page = (Path(__file__).parents[1] / "docs" / "configuration.md").read_text()
    assert page == res.stdout
    for model in settings.SECTIONS.values():
        for key in model.model_fields:
            assert f"| `{key}` |" in page


@pytest.mark.parametrize("change", [
    {"final_state": {"xx": 1}},                       # unknown state component
    {"nlp": {"nodes": 1}},                            # too small a grid
    {"nlp": {"nodes": 100, "refine": [100, 400]}},    # both
    {"stpp": {"switches": 51}},
    {"vehicle": {"mass": 1}},                         # an inline vehicle, incomplete
    {"speed": 3},                                     # unknown key
])
def test_bad_missions_fail_the_schema_and_the_validator(tmp_path, change):
    data = yaml.safe_load((CONFIGS / "paper_mission.yaml").read_text())
    data["vehicle"] = str(CONFIGS / data["vehicle"])
    data.update(change)
    with pytest.raises(jsonschema.ValidationError):
        _validator(mission_schema()).validate(data)
    path = Path(tmp_path) / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError):
        c.load_mission(path)

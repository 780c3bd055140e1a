"""Parameter objects survive JSON files, and bad files fail naming what is wrong."""

import json

import pytest

import mckibben_env as me
from mckibben_env.serialization import load_json, save_json


@pytest.mark.parametrize(
    "value",
    [
        me.Rig(damping=0.4, muscle2=me.Muscle(rest_length=0.15)),
        me.Muscle(rest_radius=0.007),
        me.Noise(pressure_quantum=500.0),
        me.Randomization(damping=(0.5, 0.9)),
    ],
)
def test_parameter_objects_round_trip_through_json_files(tmp_path, value):
    path = tmp_path / "value.json"
    save_json(value, path)
    assert load_json(path) == value


def test_a_hand_edited_file_with_a_bad_value_names_the_file_and_field(tmp_path):
    path = tmp_path / "rig.json"
    save_json(me.Rig(), path)
    data = json.loads(path.read_text())
    data["fields"]["inertia"] = -2.0
    path.write_text(json.dumps(data))
    with pytest.raises(me.ParameterError, match=r"rig\.json: Rig\.inertia = -2"):
        load_json(path)


def test_unknown_types_and_malformed_files_are_rejected(tmp_path):
    path = tmp_path / "thing.json"
    path.write_text(json.dumps({"type": "Pulley", "fields": {}}))
    with pytest.raises(me.ParameterError, match="Pulley"):
        load_json(path)
    path.write_text("{not json")
    with pytest.raises(me.ParameterError, match="not valid JSON"):
        load_json(path)

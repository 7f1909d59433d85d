"""Configs are validated on load; errors name the field, the allowed range and the value."""

import pytest

from acemsl.config import ConfigError, SimConfig, load_config, parse_room, validate


def test_defaults_are_the_papers():
    c = SimConfig()
    assert c.room_size == (5.0, 5.0, 3.0)
    assert c.image_size == 224 and c.dynamics == "velocity"
    assert c.light_intensity == (0.2, 1.0) and c.target_scale == (0.2, 0.3)
    assert c.start_noise_radius == 0.2 and c.start_yaw_noise_deg == 30.0
    assert c.decision_dt == pytest.approx(0.1)


@pytest.mark.parametrize(
    "field,value,expect",
    [
        ("n_drones", 9, r"n_drones: .*allowed: \[1, 8\].*got 9"),
        ("image_size", 8, r"image_size: .*\[16, 512\]"),
        ("dynamics", "jet", r"dynamics: .*'velocity'.*'quadrotor'"),
        ("room", "5x5", r"room: expected 'WxLxH'"),
        ("room", "50x5x3", r"room: width and length must be in \[3, 20\]"),
        ("light_intensity", (0.9, 0.1), r"light_intensity: .*min <= max"),
        ("physics_dt", 0.5, r"physics_dt: .*\[0.001, 0.05\].*got 0.5"),
    ],
)
def test_bad_values_name_field_and_range(field, value, expect):
    with pytest.raises(ConfigError, match=expect):
        validate(SimConfig, {field: value})


def test_nested_and_unknown_fields():
    with pytest.raises(ConfigError, match=r"velocity.tau: .*\[0.01, 2.0\]"):
        validate(SimConfig, {"velocity": {"tau": 5}})
    with pytest.raises(ConfigError, match=r"n_drone: unknown field \(known fields: .*n_drones"):
        validate(SimConfig, {"n_drone": 2})


def test_render_workers_cannot_exceed_envs():
    with pytest.raises(ConfigError, match="render_workers"):
        validate(SimConfig, {"n_envs": 2, "render_workers": 3})


def test_yaml_round_trip_and_file_errors(tmp_path):
    p = tmp_path / "sim.yaml"
    p.write_text("room: 8x8x3\nn_drones: 3\nimage_size: 64\nvelocity:\n  tau: 0.3\n")
    c = load_config(p)
    assert c.room_size == (8.0, 8.0, 3.0) and c.n_drones == 3 and c.velocity.tau == 0.3
    p.write_text("n_drones: 0\n")
    with pytest.raises(ConfigError, match=r"(?s)sim.yaml: .*n_drones"):
        load_config(p)
    p.write_text("- a list\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(p)


def test_parse_room():
    assert parse_room("10x10x3") == (10.0, 10.0, 3.0)
    assert parse_room(" 6.5 x 4 x 2.5 ") == (6.5, 4.0, 2.5)


def test_randomise_training_names_the_training_ranges():
    from acemsl.config import TRAINING_APPEARANCE, TRAINING_CAMERA, ConfigError, SimConfig, validate

    s = validate(SimConfig, {"randomise": {"camera": "training", "appearance": "training"}})
    assert s.randomise.camera == validate(SimConfig, {"randomise": {"camera": TRAINING_CAMERA}}).randomise.camera
    assert s.randomise.appearance.texture == TRAINING_APPEARANCE["texture"] > 0
    assert s.randomise.camera.exposure_stops == tuple(TRAINING_CAMERA["exposure_stops"])
    with pytest.raises(ConfigError, match="randomise.camera: expected a mapping of settings or 'training'"):
        validate(SimConfig, {"randomise": {"camera": "train"}})

"""Configs are validated on load; errors name the field, the allowed range and the value."""

from pathlib import Path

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
    with pytest.raises(ConfigError, match="randomise.appearance: expected a mapping of settings or 'training' or 'training-wide'"):
        validate(SimConfig, {"randomise": {"appearance": "wide"}})
    wide = validate(SimConfig, {"randomise": {"appearance": "training-wide"}}).randomise.appearance
    assert len(wide.texture_families) == 12 and wide.texture == TRAINING_APPEARANCE["texture"]


# ---------------------------------------------------------------- the extensions' sub-configs
LEGACY_RUN = Path(__file__).parent / "data" / "legacy_run_config.yaml"


def test_a_run_config_saved_before_the_sub_configs_loads_and_round_trips():
    import json

    import yaml

    from acemsl.config import TrainConfig
    from acemsl.registry import resolve_config

    data = yaml.safe_load(LEGACY_RUN.read_text())
    assert data["net"]["freeze_encoder"] is True and data["ppo"]["teacher_bc"] == 0.0  # the old, flat keys
    cfg = validate(TrainConfig, data)
    assert cfg.net.encoder.init == "acemsl/models/encoder64.pt" and cfg.net.encoder.freeze is True
    sim, reward, ppo = cfg.env.sim, cfg.env.reward, cfg.ppo
    assert sim.near_spot is sim.start_near is sim.start_low is None
    assert reward.coverage is reward.approach is reward.separation is None
    assert ppo.aux_target is ppo.teacher is None and cfg.net.critic_target is False
    # the same configuration as the arm resolved anew in the new form (so --resume accepts the run)
    new = resolve_config("acemsl", "cpu", 0, ["net.encoder.init=acemsl/models/encoder64.pt", "net.encoder.freeze=true"])
    assert new.model_dump() == cfg.model_dump()
    # the migrated config round-trips unchanged: model_dump, and the YAML a run directory writes
    assert validate(TrainConfig, cfg.model_dump()) == cfg
    text = yaml.safe_dump(json.loads(cfg.model_dump_json()), sort_keys=False)
    assert "near_spot: null" in text and "freeze_encoder" not in text
    assert validate(TrainConfig, yaml.safe_load(text)).model_dump() == cfg.model_dump()


def test_legacy_flat_keys_migrate_to_the_sub_configs():
    from acemsl.config import NetworkConfig, PPOConfig, RewardConfig, TrainConfig

    sim = validate(SimConfig, {"near_spot": 0.3, "near_spot_gap": [0.1, 0.2], "start_near": 0.5,
                               "start_near_distance": [1.0, 2.5], "start_near_height": [0.0, 0.5],
                               "start_low": 0.25, "start_low_height": [0.4, 0.5]})
    assert sim.near_spot.model_dump() == {"share": 0.3, "gap": (0.1, 0.2)}
    assert sim.start_near.model_dump() == {"share": 0.5, "distance": (1.0, 2.5), "height": (0.0, 0.5)}
    assert sim.start_low.model_dump() == {"share": 0.25, "height": (0.4, 0.5)}
    reward = validate(RewardConfig, {"coverage": 0.05, "coverage_cell": 1.0, "approach": 1.0, "approach_by": "team",
                                     "separation": 0.02, "separation_radius": 0.8})
    assert reward.coverage.model_dump() == {"bonus": 0.05, "cell": 1.0}
    assert reward.approach.model_dump() == {"weight": 1.0, "by": "team"}
    assert reward.separation.model_dump() == {"weight": 0.02, "radius": 0.8}
    net = validate(NetworkConfig, {"encoder_init": "enc.pt", "freeze_encoder": False, "critic_target": True})
    assert net.encoder.model_dump() == {"init": "enc.pt", "freeze": False} and net.critic_target
    assert validate(NetworkConfig, {"freeze_encoder": True}).encoder.model_dump() == {"init": None, "freeze": True}
    assert validate(NetworkConfig, {"encoder_init": None, "freeze_encoder": False}).encoder is None
    ppo = validate(PPOConfig, {"aux_target": 2.0, "teacher_bc": 1.0, "teacher_bc_schedule": "linear", "teacher_arrive": 0.3,
                               "teacher_voxel": 0.1, "teacher_speed": 1.0, "teacher_lookahead": 12, "teacher_clearance": 0.6})
    assert ppo.aux_target.weight == 2.0
    assert ppo.teacher.model_dump() == {"weight": 1.0, "schedule": "linear", "arrive": 0.3, "voxel": 0.1, "speed": 1.0,
                                        "lookahead": 12, "clearance": 0.6, "route": "spots", "sweep_spacing": 1.25,
                                        "spin": 0.5}
    # off (0) with the old defaults beside it: None, silently (saved configs carry every field)
    off = validate(PPOConfig, {"aux_target": 0.0, "teacher_bc": 0.0, "teacher_bc_schedule": "constant", "teacher_speed": 0.6})
    assert off.aux_target is None and off.teacher is None and off == PPOConfig()
    assert validate(SimConfig, {"near_spot": 0.0, "near_spot_gap": (0.05, 0.4)}) == SimConfig()
    # off with a setting that is not the old default: refused, naming where it lives now
    with pytest.raises(ConfigError, match=r"ppo.teacher_speed: the teacher's settings now live in ppo.teacher "
                                          r"\(ppo.teacher.speed\); set ppo.teacher.weight to turn it on"):
        validate(PPOConfig, {"teacher_speed": 1.0})
    with pytest.raises(ConfigError, match=r"env.sim.start_low_height: .*env.sim.start_low.height.*env.sim.start_low.share"):
        validate(TrainConfig, {"method": "m", "preset": "p", "stages": [{"name": "s"}],
                               "env": {"sim": {"start_low": 0, "start_low_height": [0.3, 0.4]}}})
    # a legacy value out of range is reported on the new field, with its allowed range
    with pytest.raises(ConfigError, match=r"near_spot.share: .*\(allowed: \(0, 1\]\); got 1.5"):
        validate(SimConfig, {"near_spot": 1.5})
    # legacy keys beside the new form update it (an old --set on top of a new recipe)
    both = validate(PPOConfig, {"teacher": {"weight": 1.0, "speed": 1.0}, "teacher_lookahead": 12})
    assert both.teacher.speed == 1.0 and both.teacher.lookahead == 12


def test_the_sub_configs_name_their_ranges_and_fields():
    from acemsl.config import PPOConfig, TrainConfig

    base = {"method": "m", "preset": "p", "stages": [{"name": "s"}]}
    with pytest.raises(ConfigError, match=r"env.sim.near_spot.share: .*\(allowed: \(0, 1\]\); got 0"):
        validate(TrainConfig, {**base, "env": {"sim": {"near_spot": {"share": 0}}}})
    with pytest.raises(ConfigError, match=r"env.reward.approach.by: .*allowed: one of 'drone', 'team'"):
        validate(TrainConfig, {**base, "env": {"reward": {"approach": {"weight": 1, "by": "all"}}}})
    with pytest.raises(ConfigError, match=r"ppo.teacher.weight: Field required \(allowed: \(0, 100\]\)"):
        validate(TrainConfig, {**base, "ppo": {"teacher": {"speed": 1.0}}})
    with pytest.raises(ConfigError, match=r"net.encoder.frozen: unknown field \(known fields: init, freeze\)"):
        validate(TrainConfig, {**base, "net": {"encoder": {"frozen": True}}})
    with pytest.raises(ConfigError, match=r"ppo.teacher.lookahead: .*\[1, 40\]"):
        validate(PPOConfig, {"teacher": {"weight": 1, "lookahead": 0}}, prefix="ppo.")
    # the PPO-only extensions are refused with a SAC stage, on load
    sac = {**base, "stages": [{"name": "s", "algo": "sac"}]}
    validate(TrainConfig, {**sac, "net": {"encoder": {"init": "enc.pt", "freeze": True}}})  # frozen: SAC shares it
    for extra, words in (({"net": {"encoder": {"init": "enc.pt"}}}, "net.encoder: stage 's' trains SAC.*must be frozen"),
                         ({"net": {"critic_target": True}}, "net.critic_target: stage 's' trains SAC"),
                         ({"net": {"input_norm": "channel"}}, "net.input_norm: stage 's' trains SAC"),
                         ({"ppo": {"teacher": {"weight": 1}}}, "ppo.teacher: stage 's' trains SAC")):
        with pytest.raises(ConfigError, match=words):
            validate(TrainConfig, {**sac, **extra})


def test_set_overrides_turn_an_absent_sub_config_on_and_legacy_ones_still_work():
    from acemsl.registry import config_command, resolve_config

    new = resolve_config("acemsl", "cpu", 0, ["net.encoder.init=enc.pt", "net.encoder.freeze=true",
                                             "ppo.teacher.weight=1.0", "ppo.teacher.speed=1.0",
                                             "env.sim.start_near.share=0.5"])
    old = resolve_config("acemsl", "cpu", 0, ["net.encoder_init=enc.pt", "net.freeze_encoder=true",
                                             "ppo.teacher_bc=1.0", "ppo.teacher_speed=1.0", "env.sim.start_near=0.5"])
    assert new == old and new.net.encoder.init == "enc.pt" and new.env.sim.start_near.distance == (0.8, 2.0)
    # the command of a config: nothing for absent sub-configs, the required and changed fields of a set one
    cmd = config_command(new)
    for part in ("--set net.encoder.init=enc.pt", "--set net.encoder.freeze=true", "--set ppo.teacher.weight=1.0",
                 "--set ppo.teacher.speed=1.0", "--set env.sim.start_near.share=0.5"):
        assert part in cmd
    assert "near_spot" not in cmd and "teacher.voxel" not in cmd and "start_near.distance" not in cmd
    sets = [p.strip() for p in cmd.split(" --run-dir")[0].split("--set ")[1:]]
    assert resolve_config("acemsl", "cpu", 0, sets) == new
    assert config_command(resolve_config("acemsl", "cpu", 0)) == "acemsl train --method acemsl --preset cpu --seed 0 --run-dir RUN"
    with pytest.raises(ConfigError, match=r"env.sim.near_spot is 0.3, not a mapping"):
        resolve_config("acemsl", "cpu", 0, ["env.sim.near_spot=0.3", "env.sim.near_spot.gap=[0.1, 0.2]"])

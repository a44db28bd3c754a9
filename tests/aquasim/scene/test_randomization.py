"""Domain randomisation: log ranges, dataset-config overrides of scene keys, and viewpoints kept physical."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from aquasim.dataset.build import plan_dataset, scene_digests
from aquasim.dataset.config import CONFIGS_DIR, config_from_dict, config_from_record, load_dataset_config
from aquasim.errors import AquaSimError
from aquasim.scene.ranges import draw_range, range_ends, range_problem
from aquasim.scene.spec import (
    CLEARANCE_M,
    available_scenes,
    check_scene_overrides,
    load_scene,
    sample_scene,
    with_overrides,
)
from aquasim.sensors.trajectory import camera_poses

RANDOMIZED = CONFIGS_DIR / "randomized.toml"
RANDOMIZED_SHORT = CONFIGS_DIR / "randomized_short.toml"


def test_a_log_range_is_uniform_in_the_log_and_stays_inside_its_ends():
    rng = np.random.default_rng(3)
    draws = np.array([draw_range(rng, {"log": [0.005, 0.8]}) for _ in range(4000)])
    assert draws.min() >= 0.005 and draws.max() <= 0.8
    logs = (np.log(draws) - math.log(0.005)) / (math.log(0.8) - math.log(0.005))
    assert stats.kstest(logs, "uniform").pvalue > 0.01
    assert stats.kstest((draws - 0.005) / 0.795, "uniform").pvalue < 1e-6  # and not uniform in the value


@pytest.mark.parametrize("value", [{"log": [0.0, 1.0]}, {"log": [2.0, 1.0]}, {"log": 3.0}, {"lin": [1, 2]}, [1.0], "x"])
def test_bad_ranges_say_what_is_allowed(value):
    assert range_problem(value)
    with pytest.raises(AquaSimError, match=r"cfg: overrides\.all\.waves\.height_m = .* expected .*low <= high"):
        check_scene_overrides("cfg", "overrides.all.", {"waves": {"height_m": value}})


def test_an_unknown_override_key_is_named_with_a_close_match():
    with pytest.raises(AquaSimError, match=r"unknown key overrides\.all\.waves\.hieght_m \(did you mean 'height_m'"):
        check_scene_overrides("cfg", "overrides.all.", {"waves": {"hieght_m": 0.1}})
    with pytest.raises(AquaSimError, match=r"unknown key overrides\.all\.objects"):
        check_scene_overrides("cfg", "overrides.all.", {"objects": []})


def _raw(**changes) -> dict:
    raw = {
        "scenes": ["harbor", "reef"],
        "sequences_per_scene": 2,
        "frames_per_sequence": 2,
        "overrides": {
            "all": {"waves": {"height_m": 0.01}, "rig": {"speed_m_s": 0.0}},
            "reef": {"waves": {"height_m": 0.3}},
        },
    }
    raw.update(changes)
    return raw


def test_overrides_replace_the_scene_keys_all_first_then_per_scene_and_survive_the_job_record():
    config = config_from_dict(_raw(), "cfg")
    plans = {p.scene: p for p in plan_dataset(config)}
    assert plans["harbor"].scene_overrides == {"waves": {"height_m": 0.01}, "rig": {"speed_m_s": 0.0}}
    assert plans["reef"].scene_overrides == {"waves": {"height_m": 0.3}, "rig": {"speed_m_s": 0.0}}
    spec = with_overrides(load_scene("reef"), plans["reef"].scene_overrides)
    assert spec.sections["waves"]["height_m"] == 0.3
    assert spec.sections["waves"]["choppiness"] == load_scene("reef").sections["waves"]["choppiness"]
    desc = sample_scene(spec, plans["reef"].seed, 2, 64, 36, "below")
    assert desc.water.waves.height_m == 0.3 and desc.parameters["drawn"]["rig"]["speed_m_s"] == 0.0
    assert config_from_record(config.record(), "job.json") == config
    assert scene_digests(config) != scene_digests(config_from_dict(_raw(overrides={}), "cfg"))
    assert "overrides" not in config_from_dict(_raw(overrides={}), "cfg").record()


@pytest.mark.parametrize(
    "overrides, needle",
    [
        ({"lake": {}}, r"unknown key overrides\.lake"),
        ({"all": {"water": {"jerlov": "II", "colour": [0.1, 0.2, 0.3]}}}, "both jerlov and free optics"),
        ({"all": {"water": {"jerlov": "II"}}, "reef": {"water": {"turbidity_per_m": 0.2}}}, r"all \+ reef"),
        ({"all": {"rig": {"shutter": 2.0}}}, r"overrides\.all\.rig\.shutter = 2\.0 .* values in 0\.\.1"),
    ],
)
def test_bad_overrides_name_the_file_and_key(overrides, needle):
    with pytest.raises(AquaSimError, match=needle):
        config_from_dict(_raw(overrides=overrides), "cfg")


def _axis_hits_water_within(T_world_cam: np.ndarray) -> float:
    """Horizontal distance at which the optical axis meets the mean water level (inf if it never does)."""
    origin, axis = T_world_cam[:3, 3], T_world_cam[:3, 2]
    if axis[2] >= 0:
        return math.inf
    return float(np.hypot(*(axis[:2] * (-origin[2] / axis[2]))))


#: Seeds of the rig-placement draws: the first ten in every run, the other twenty in `make test-all`.
RIG_SEEDS = [range(10), pytest.param(range(10, 30), marks=pytest.mark.slow)]


def _seed_ids(seeds: range) -> str:
    return f"seeds{seeds.start}-{seeds.stop - 1}"


@pytest.mark.parametrize("seeds", RIG_SEEDS, ids=_seed_ids)
@pytest.mark.parametrize("scene", ["pond", "open_sea"])
def test_a_rig_above_stays_clear_of_the_crests_and_looks_at_the_water(scene, seeds):
    spec = with_overrides(
        load_scene(scene),
        {"waves": {"height_m": 0.6}, "rig": {"above_height_m": [0.3, 40.0], "above_pitch_deg": [0.0, 5.0]}},
    )
    for seed in seeds:
        desc = sample_scene(spec, seed, 4, 64, 36, "above")
        heights = desc.cam_poses[:, :, 2, 3]
        assert heights.min() > 0.6 + CLEARANCE_M - 0.06  # the cameras sit 5 cm off the IMU, which heaves 8 cm
        reach = 0.45 * desc.water.size_m
        calm = replace(desc.trajectory, heave=(), sway=(), roll=(), pitch=(), yaw=())  # the mean attitude
        T_world_cam0 = camera_poses(calm, np.array(desc.parameters["T_cam0_imu"]), np.array([0.0]))[0]
        assert _axis_hits_water_within(T_world_cam0) < reach
        drawn = desc.parameters["drawn"]["rig"]
        assert drawn["above_pitch_deg"] <= 55.0 + 1e-9
        if "viewpoint_limited_from" in drawn:
            assert drawn["viewpoint_limited_from"] != [drawn["above_height_m"], drawn["above_pitch_deg"]]


def test_a_rig_below_stays_between_the_troughs_and_the_floor():
    spec = with_overrides(load_scene("pond"), {"waves": {"height_m": 0.5}, "rig": {"below_depth_m": [0.05, 9.0]}})
    limited = 0
    for seed in range(30):
        desc = sample_scene(spec, seed, 4, 64, 36, "below")
        z = desc.cam_poses[:, :, 2, 3]
        assert z.max() < -(0.5 + CLEARANCE_M) + 0.06
        assert z.min() > -desc.floor.depth_m + 2 * CLEARANCE_M - 0.06
        limited += "viewpoint_limited_from" in desc.parameters["drawn"]["rig"]
    assert limited > 10


def test_too_shallow_a_floor_for_the_waves_is_refused_in_one_line():
    spec = with_overrides(load_scene("pond"), {"waves": {"height_m": 1.5}, "water": {"floor_depth_m": 1.6}})
    with pytest.raises(AquaSimError, match=r"water\.floor_depth_m 1\.6 m is too shallow for waves\.height_m 1\.5 m"):
        sample_scene(spec, 0, 2, 64, 36, "below")


#: Seeds of the shipped scenes' draws: the first ten in every run, the other thirty in `make test-all`.
SHIPPED_SEEDS = [range(10), pytest.param(range(10, 40), marks=pytest.mark.slow)]


@pytest.mark.parametrize("seeds", SHIPPED_SEEDS, ids=_seed_ids)
@pytest.mark.parametrize("scene", available_scenes())
def test_the_viewpoint_rules_move_no_shipped_scene(scene, seeds):
    """The rules only bind where a draw was unphysical: every dataset made before them keeps its bytes."""
    spec = load_scene(scene)
    for seed in seeds:
        for placement in ("above", "below"):
            assert (
                "viewpoint_limited_from"
                not in sample_scene(spec, seed, 1, 64, 36, placement).parameters["drawn"]["rig"]
            )


@pytest.mark.parametrize(
    "path",
    # The short config's overrides are the long one's (checked below), drawn for 252 sequences instead of 98.
    [RANDOMIZED, pytest.param(RANDOMIZED_SHORT, marks=pytest.mark.slow)],
    ids=lambda path: path.stem,
)
def test_the_randomized_configs_draw_dynamics_and_viewpoints_alike_for_seen_and_unseen_looks(path):
    config = load_dataset_config(path)
    unseen = {"pond", "lake_dusk"}
    waves = {"seen": [], "unseen": []}
    sources, pitches_below = set(), []
    for plan in plan_dataset(config):
        spec = with_overrides(load_scene(plan.scene), plan.scene_overrides)
        desc = sample_scene(spec, plan.seed, plan.n_frames, 64, 36, plan.camera)
        group = "unseen" if plan.scene in unseen else "seen"
        waves[group].append(desc.water.waves.height_m)
        if group == "seen":
            sources.add(desc.environment.source)
            if plan.camera == "below":
                pitches_below.append(desc.parameters["drawn"]["rig"]["below_pitch_deg"])
    seen = np.array(waves["seen"])
    assert np.mean(seen < 0.02) > 0.15 and np.mean(seen > 0.3) > 0.1  # glassy and rough water both trained on
    assert stats.ks_2samp(np.log(seen), np.log(waves["unseen"])).pvalue > 0.05
    assert not sources & {"forest", "courtyard"}  # the held-out photographs
    assert min(pitches_below) < -20 and max(pitches_below) > 20  # looking up at the surface and down at the floor


def test_the_short_randomized_config_is_the_long_one_cut_into_more_sequences_with_a_larger_val_split():
    long, short = load_dataset_config(RANDOMIZED), load_dataset_config(RANDOMIZED_SHORT)
    assert short.scenes == long.scenes and short.settings == long.settings
    assert all(short.scene_overrides(scene) == long.scene_overrides(scene) for scene in long.scenes)
    plans = plan_dataset(short)
    assert sum(p.n_frames for p in plans) >= sum(p.n_frames for p in plan_dataset(long)) * 0.85
    unseen = {"pond", "lake_dusk"}
    seen_splits = Counter(p.split for p in plans if p.scene not in unseen)
    assert seen_splits == {"train": 120, "val": 30, "test": 30}
    for scene in long.scenes:  # three val and three test sequences above and below in every look
        for camera in ("above", "below"):
            counts = Counter(p.split for p in plans if p.scene == scene and p.camera == camera)
            assert counts == {"train": 12, "val": 3, "test": 3}
    assert sum(p.n_frames for p in plans if p.scene in unseen) >= 200


def test_a_mix_draws_each_of_its_ranges_equally_often_and_stays_inside_their_ends():
    mix = {"mix": [[0.0, 1.0], {"log": [10.0, 100.0]}, 5.0]}
    rng = np.random.default_rng(4)
    draws = np.array([draw_range(rng, mix) for _ in range(6000)])
    parts = [(draws <= 1.0), (draws >= 10.0), (draws == 5.0)]
    assert all(part.sum() > 1800 for part in parts) and sum(part.sum() for part in parts) == len(draws)
    assert stats.chisquare([part.sum() for part in parts]).pvalue > 0.01
    assert stats.kstest(draws[parts[0]], "uniform").pvalue > 0.01  # each part keeps its own law
    assert stats.kstest(np.log10(draws[parts[1]]) - 1.0, "uniform").pvalue > 0.01
    assert range_ends(mix) == (0.0, 100.0)


@pytest.mark.parametrize(
    "value",
    [{"mix": []}, {"mix": [[2.0, 1.0]]}, {"mix": [{"mix": [1.0]}]}, {"mix": 1.0}, {"mix": [1.0], "log": [1.0, 2.0]}],
)
def test_bad_mixes_say_what_is_allowed(value):
    assert range_problem(value)
    with pytest.raises(AquaSimError, match=r"cfg: overrides\.all\.waves\.height_m = .* expected .*mix"):
        check_scene_overrides("cfg", "overrides.all.", {"waves": {"height_m": value}})


def test_a_mix_reaching_outside_a_keys_bounds_is_refused():
    with pytest.raises(AquaSimError, match=r"rig\.shutter = .* expected values in 0\.\.1"):
        check_scene_overrides("cfg", "overrides.all.", {"rig": {"shutter": {"mix": [[0.0, 0.5], [0.5, 2.0]]}}})


def _shares_above_the_horizon(config) -> dict[str, float]:
    """Of the seen looks' training pixels, by camera, the share above the horizon: from above real by geometry
    (a reflection never rises above it), from below the surface seen from under it. From each sequence's drawn
    pitch (down positive, above and below alike) and field of view: a pinhole, the horizon at infinity."""
    width, height = config.resolution
    shares: dict[str, list[float]] = {"above": [], "below": []}
    for plan in plan_dataset(config):
        if plan.split != "train" or plan.scene in ("pond", "lake_dusk"):
            continue
        spec = with_overrides(load_scene(plan.scene), plan.scene_overrides)
        rig = sample_scene(spec, plan.seed, plan.n_frames, width, height, plan.camera).parameters["drawn"]["rig"]
        focal = (width / 2) / math.tan(math.radians(rig["fov_deg"]) / 2)
        horizon_row = (height - 1) / 2 - focal * math.tan(math.radians(rig[f"{plan.camera}_pitch_deg"]))
        shares[plan.camera].append(min(max(horizon_row, 0.0), height) / height)
    return {camera: float(np.mean(values)) for camera, values in shares.items()}


def test_the_horizon_config_is_the_short_one_but_for_three_viewpoint_keys():
    short, horizon = load_dataset_config(RANDOMIZED_SHORT), load_dataset_config(CONFIGS_DIR / "randomized_horizon.toml")
    assert plan_dataset(horizon) == [
        replace(p, scene_overrides=horizon.scene_overrides(p.scene)) for p in plan_dataset(short)
    ]  # same sequences, seeds and splits
    for scene in short.scenes:
        changed = {
            k
            for k, v in horizon.scene_overrides(scene)["rig"].items()
            if short.scene_overrides(scene)["rig"].get(k) != v
        }
        assert changed == {"above_height_m", "above_pitch_deg", "below_pitch_deg"}
        rest = {section: table for section, table in horizon.scene_overrides(scene).items() if section != "rig"}
        assert rest == {s: t for s, t in short.scene_overrides(scene).items() if s != "rig"}


@pytest.mark.slow  # draws the viewpoints of every seen training sequence of three configs
def test_the_horizon_config_shows_more_of_the_view_above_the_horizon():
    short, horizon = load_dataset_config(RANDOMIZED_SHORT), load_dataset_config(CONFIGS_DIR / "randomized_horizon.toml")
    before, after = _shares_above_the_horizon(short), _shares_above_the_horizon(horizon)
    scene_files = _shares_above_the_horizon(load_dataset_config(CONFIGS_DIR / "default.toml"))
    # measured: above 6.2% -> 20.7% (scene files 32.8%), below 44.9% -> 62.3% (87.1%)
    assert before["above"] < 0.08 and after["above"] > 3 * before["above"] and scene_files["above"] > 0.3
    assert before["below"] < 0.5 and after["below"] > before["below"] + 0.1 and scene_files["below"] > 0.8

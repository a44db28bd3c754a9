"""Dataset configs and plans, without rendering: validation, the repository's configs, splits, lengths, shards."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from aquasim.dataset.build import (
    Shard,
    build_dataset,
    build_record,
    check_lenses,
    frame_counts,
    plan_dataset,
    scene_digests,
    select_scenes,
)
from aquasim.dataset.config import (
    CONFIGS_DIR,
    available_configs,
    config_from_dict,
    config_from_record,
    load_dataset_config,
)
from aquasim.dataset.workers import frame_chunks
from aquasim.errors import AquaSimError
from aquasim.render.jobs import prepare_output
from tests.aquasim.dataset_helpers import TINY_CONFIG, aquasim, aquasim_here, one_line_error

BASE = {"scenes": ["harbor"], "sequences_per_scene": 3, "frames_per_sequence": 2}


def test_paper_config_has_the_papers_size_split_and_resolution():
    config = load_dataset_config(CONFIGS_DIR / "paper.toml")
    plans = plan_dataset(config)
    assert config.resolution == (960, 540)
    assert sum(p.n_frames for p in plans) == 3012  # the paper's stereo pairs
    assert all(60 <= p.n_frames <= 120 for p in plans)
    splits = Counter(p.split for p in plans)
    assert (splits["train"], splits["val"], splits["test"]) == (32, 2, 6)  # 80:5:15 of 40 sequences
    for scene in config.scenes:
        assert Counter(p.camera for p in plans if p.scene == scene) == {"above": 4, "below": 4}


def test_default_config_covers_every_scene_above_and_below_and_every_split():
    config = load_dataset_config(CONFIGS_DIR / "default.toml")
    plans = plan_dataset(config)
    assert set(config.scenes) == {"harbor", "open_sea", "pond", "reef", "lake_dusk"}
    for scene in config.scenes:
        assert {p.camera for p in plans if p.scene == scene} == {"above", "below"}
    assert Counter(p.split for p in plans) == {"train": 16, "val": 1, "test": 3}
    assert all(p.n_frames >= 2 for p in plans)  # MARVIS trains on (t-1, t) pairs


def test_plans_are_deterministic_with_distinct_seeds_that_follow_the_config_seed():
    config = config_from_dict(BASE | {"seed": 7, "sequences_per_scene": 6}, "test")
    plans = plan_dataset(config)
    assert plans == plan_dataset(config_from_dict(BASE | {"seed": 7, "sequences_per_scene": 6}, "test"))
    assert len({p.seed for p in plans}) == len(plans)
    other = plan_dataset(config_from_dict(BASE | {"seed": 8, "sequences_per_scene": 6}, "test"))
    assert {p.seed for p in plans}.isdisjoint(p.seed for p in other)
    assert [p.seq_id for p in plans] == [f"harbor/seq_{k:04d}" for k in range(6)]


@pytest.mark.parametrize("per_scene", [1, 2, 3, 5])
def test_every_split_is_non_empty_from_three_sequences_on(per_scene):
    config = config_from_dict(BASE | {"scenes": ["harbor", "pond", "reef"], "sequences_per_scene": per_scene}, "test")
    assert set(Counter(p.split for p in plan_dataset(config))) == {"train", "val", "test"}


def test_split_ratios_set_each_splits_share_over_the_whole_job():
    config = config_from_dict(
        BASE
        | {"scenes": ["harbor", "pond"], "sequences_per_scene": 10, "splits": {"train": 0.5, "val": 0.3, "test": 0.2}},
        "test",
    )
    assert Counter(p.split for p in plan_dataset(config)) == {"train": 10, "val": 6, "test": 4}
    no_val = config_from_dict(BASE | {"splits": {"train": 0.8, "val": 0, "test": 0.2}}, "test")
    assert "val" not in Counter(p.split for p in plan_dataset(no_val))  # a zero share stays empty


def test_stratified_splits_put_every_scene_and_camera_in_every_split_at_the_ratios():
    scenes = ["harbor", "open_sea", "reef", "pond", "lake_dusk"]
    table = {"train": 0.7, "val": 0.15, "test": 0.15}
    config = config_from_dict(
        BASE
        | {"scenes": scenes, "sequences_per_scene": 14, "seed": 3, "splits": table | {"stratify": ["camera", "scene"]}},
        "test",
    )
    assert config.split_stratify == ("scene", "camera")
    plans = plan_dataset(config)
    for scene in scenes:
        for camera in ("above", "below"):  # floor(7 x 0.15) = 1 each, the remainder to train
            group = [p.split for p in plans if p.scene == scene and p.camera == camera]
            assert Counter(group) == {"train": 5, "val": 1, "test": 1}
    assert len({tuple(p.split for p in plans if p.scene == scene) for scene in scenes}) > 1  # shuffled per group
    by_scene = plan_dataset(
        config_from_dict(
            BASE | {"scenes": scenes, "sequences_per_scene": 14, "seed": 3, "splits": table | {"stratify": ["scene"]}},
            "test",
        )
    )
    for scene in scenes:  # floor(14 x 0.15) = 2
        assert Counter(p.split for p in by_scene if p.scene == scene) == {"train": 10, "val": 2, "test": 2}
    over_job = plan_dataset(
        config_from_dict(BASE | {"scenes": scenes, "sequences_per_scene": 14, "seed": 3, "splits": table}, "test")
    )
    assert Counter(p.split for p in over_job) == {"train": 50, "val": 10, "test": 10}
    assert [(p.seed, p.camera) for p in over_job] == [(p.seed, p.camera) for p in plans]  # only splits change
    assert config_from_record(config.record(), "job.json") == config
    default = config_from_dict(BASE, "test")
    assert "splits" not in default.record()  # job.json of a config without [splits] reads as before the key
    assert (
        config_from_dict(BASE | {"splits": {"train": 0.8, "val": 0.05, "test": 0.15}}, "t").record() == default.record()
    )


def test_camera_modes():
    def cameras(mode):
        plans = plan_dataset(config_from_dict(BASE | {"scenes": ["harbor", "pond"], "camera": mode}, "test"))
        return [(p.scene, p.camera) for p in plans]

    assert cameras("alternate") == [
        ("harbor", "above"),
        ("harbor", "below"),
        ("harbor", "above"),
        ("pond", "above"),
        ("pond", "below"),
        ("pond", "above"),
    ]
    assert {c for _, c in cameras("below")} == {"below"}
    assert {c for _, c in cameras("scene")} == {None}  # sample_scene then uses the scene file's rig.camera
    # A table by scene: pond's cameras all below (a hull's family), the rest as "all" says.
    table = {"all": "alternate", "pond": "below"}
    assert cameras(table) == cameras("alternate")[:3] + [("pond", "below")] * 3
    assert cameras({"pond": "above"}) == cameras("alternate")[:3] + [("pond", "above")] * 3  # no "all": alternate
    config = config_from_dict(BASE | {"scenes": ["harbor", "pond"], "camera": table}, "test")
    assert plan_dataset(config_from_record(config.record(), "job.json")) == plan_dataset(config)


@pytest.mark.parametrize(
    "low,high,count,total",
    [(60, 120, 40, 3012), (60, 120, 40, 2400), (60, 120, 40, 4800), (5, 9, 7, 50), (3, 3, 4, 12)],
)
def test_frame_counts_stay_in_range_and_add_up_to_the_total(low, high, count, total):
    for seed in range(5):
        lengths = frame_counts(low, high, count, total, seed)
        assert sum(lengths) == total and all(low <= n <= high for n in lengths)
        assert lengths == frame_counts(low, high, count, total, seed)


def test_frame_counts_without_total_are_drawn_per_seed_inside_the_range():
    a, b = frame_counts(10, 20, 50, None, 1), frame_counts(10, 20, 50, None, 2)
    assert a != b and all(10 <= n <= 20 for n in a + b) and len(set(a)) > 3


@pytest.mark.parametrize("count", [1, 2, 3, 4, 7])
def test_shards_partition_the_plan_evenly(count):
    plans = plan_dataset(config_from_dict(BASE | {"scenes": ["harbor", "pond"], "sequences_per_scene": 7}, "test"))
    shares = [Shard(i, count).select(plans) for i in range(count)]
    assert sorted(p.index for share in shares for p in share) == list(range(len(plans)))
    assert max(map(len, shares)) - min(map(len, shares)) <= 1


@pytest.mark.parametrize("text", ["4/4", "-1/4", "a/b", "1", "1/0", "1/2/3", ""])
def test_bad_shards_are_refused(text):
    with pytest.raises(AquaSimError, match="--shard"):
        Shard.parse(text)


def test_more_shards_than_sequences_is_refused():
    plans = plan_dataset(config_from_dict(BASE, "test"))
    with pytest.raises(AquaSimError, match="at most 3 shards"):
        Shard(0, 4).select(plans)


def test_a_config_survives_its_job_record():
    config = load_dataset_config(CONFIGS_DIR / "paper.toml")
    rebuilt = config_from_record(config.record(), "job.json")
    assert plan_dataset(rebuilt) == plan_dataset(config) and rebuilt.settings == config.settings


def test_worker_chunks_cover_exactly_the_missing_frames():
    assert frame_chunks(list(range(10)), 4) == [range(0, 4), range(4, 8), range(8, 10)]
    assert frame_chunks([0, 1, 4, 5, 6], 2) == [range(0, 2), range(4, 6), range(6, 7)]
    assert frame_chunks([3], 50) == [range(3, 4)] and frame_chunks([], 5) == []


@pytest.mark.parametrize(
    "change,needles",
    [
        ({"sequences": 3}, ["unknown key sequences", "did you mean 'sequences_per_scene'"]),
        ({"scenes": []}, ["scenes = []", "non-empty list"]),
        ({"scenes": ["Harbor Bay"]}, ["scenes", "lower case"]),
        ({"scenes": ["harbor", "harbor"]}, ["scenes", "each scene once"]),
        ({"sequences_per_scene": 0}, ["sequences_per_scene = 0", ">= 1"]),
        ({"frames_per_sequence": [10, 5]}, ["frames_per_sequence = [10, 5]", "low <= high"]),
        ({"frames_per_sequence": [5, 10], "total_frames": 100}, ["total_frames = 100", "15 to 30"]),
        ({"camera": "sideways"}, ["camera = 'sideways'", "alternate, above, below, scene"]),
        ({"camera": {"all": "alternate", "reef": "below"}}, ["camera.reef = 'below'", "keyed by the config's scenes"]),
        ({"camera": {"harbor": "sideways"}}, ["camera.harbor = 'sideways'", "alternate, above, below, scene"]),
        ({"camera": {"harbor": "scene"}, "splits": {"stratify": ["camera"]}}, ["splits.stratify", 'camera = "scene"']),
        ({"render": {"preset": "ultra"}}, ["render.preset = 'ultra'", "tiny, preview, final"]),
        ({"render": {"resolution": "100"}}, ["render.resolution = '100'", "WIDTHxHEIGHT"]),
        ({"render": {"samples": 0}}, ["render.samples = 0", ">= 1"]),
        ({"render": {"engine": "povray"}}, ["render.engine = 'povray'", "cycles, eevee"]),
        ({"render": {"sample": 4}}, ["unknown key render.sample", "did you mean 'samples'"]),
        ({"render": {"virtual_labels": "yes"}}, ["render.virtual_labels", "true or false"]),
        ({"render": {"device": "tpu"}}, ["render.device = 'tpu'", "auto, cpu, gpu"]),
        ({"seed": -1}, ["seed = -1", ">= 0"]),
        ({"splits": {"train": 0.8, "val": 0.1}}, ["splits.test missing", "train, val and test together"]),
        ({"splits": {"train": 0.8, "val": 0.1, "test": 0.2}}, ["splits = ", "train + val + test = 1"]),
        ({"splits": {"train": 1.2, "val": -0.1, "test": -0.1}}, ["splits.train = 1.2", "fraction from 0 to 1"]),
        ({"splits": {"train": 0.8, "val": "a", "test": 0.1}}, ["splits.val = 'a'", "fraction from 0 to 1"]),
        ({"splits": {"stratify": ["scene", "look"]}}, ["splits.stratify = ['scene', 'look']", "scene, camera"]),
        ({"splits": {"stratify": "scene"}}, ["splits.stratify = 'scene'", "a list of distinct fields"]),
        ({"camera": "scene", "splits": {"stratify": ["camera"]}}, ["splits.stratify = ['camera']", 'camera = "scene"']),
        ({"splits": {"validation": 0.1}}, ["unknown key splits.validation"]),
        ({"splits": 0.8}, ["splits = 0.8", "a table"]),
    ],
)
def test_bad_configs_name_the_file_the_key_and_what_is_allowed(change, needles):
    with pytest.raises(AquaSimError) as caught:
        config_from_dict(BASE | change, "configs/dataset/x.toml")
    message = str(caught.value)
    assert message.startswith("configs/dataset/x.toml: ") and "\n" not in message
    for needle in needles:
        assert needle in message, message


def test_the_hull_config_rides_a_hull_for_a_third_of_its_training_sequences_and_holds_rock_cove_out():
    from aquasim.scene.spec import load_scene, sample_scene, with_overrides

    config = load_dataset_config(CONFIGS_DIR / "randomized_hull.toml")
    plans = plan_dataset(config)
    check_lenses(config, plans)  # every drawn lens unfolds its image
    specs = {scene: with_overrides(load_scene(scene), config.scene_overrides(scene)) for scene in config.scenes}
    mounts = Counter()
    for p in plans:
        rig = sample_scene(specs[p.scene], p.seed, p.n_frames, 192, 108, p.camera).parameters["drawn"]["rig"]
        part = "rock_cove" if p.scene == "rock_cove" else p.split if p.scene not in ("pond", "lake_dusk") else "unseen"
        mounts[part, rig.get("mount")] += 1
    assert mounts["train", "hull"] >= (mounts["train", "hull"] + mounts["train", "path"]) / 3
    assert mounts["rock_cove", "hull"] == config.sequences_per_scene >= 24 and mounts["rock_cove", "path"] == 0


def test_a_lens_that_folds_the_image_stops_the_build_before_anything_renders(tmp_path):
    rig = {"fov_deg": [86.0, 92.0], "k1": -0.2, "k2": [0.0, 0.01]}  # folds at these fields of view
    config = config_from_dict(BASE | {"camera": "above", "overrides": {"all": {"rig": rig}}}, "lens.toml", "lens")
    with pytest.raises(AquaSimError, match=r"lens: sequence harbor/seq_0000 \(harbor\) draws .*not invertible"):
        build_dataset(config, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing written: the check comes first
    rig["k2"] = 0.03
    good = config_from_dict(BASE | {"camera": "above", "overrides": {"all": {"rig": rig}}}, "lens.toml", "lens")
    check_lenses(good, plan_dataset(good))  # the same draws with an invertible lens pass


def test_a_missing_required_key_is_named():
    with pytest.raises(AquaSimError, match="frames_per_sequence is missing"):
        config_from_dict({"scenes": ["harbor"], "sequences_per_scene": 1}, "x.toml")


def test_cli_refuses_bad_configs_in_one_line(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text(TINY_CONFIG.format(seed=1).replace('camera = "alternate"', 'camera = "sideways"'))
    one_line_error(aquasim("dataset", "plan", "--config", broken, check=False), str(broken), "camera")
    syntax = tmp_path / "syntax.toml"
    syntax.write_text("scenes = [harbor\n")
    one_line_error(aquasim_here("dataset", "plan", "--config", syntax), str(syntax), "not valid TOML")
    one_line_error(
        aquasim_here("dataset", "plan", "--config", tmp_path / "nope.toml"),
        "no such file",
        "default.toml",
        "paper.toml",
    )
    one_line_error(
        aquasim_here(
            "dataset", "build", "--config", CONFIGS_DIR / "default.toml", "--out", tmp_path / "o", "--shard", "2/2"
        ),
        "--shard '2/2'",
    )
    one_line_error(
        aquasim_here(
            "dataset", "build", "--config", CONFIGS_DIR / "default.toml", "--out", tmp_path / "o", "--workers", "3"
        ),
        "--workers",
        "--backend ray",
    )
    assert not (tmp_path / "o").exists()


def test_missing_scenes_are_named_before_anything_is_written(tmp_path):
    config = tmp_path / "atlantis.toml"
    config.write_text(TINY_CONFIG.format(seed=1).replace('scenes = ["harbor"]', 'scenes = ["harbor", "atlantis"]'))
    out = tmp_path / "out"
    one_line_error(aquasim_here("dataset", "build", "--config", config, "--out", out), "atlantis", "known: ", "harbor")
    assert not out.exists()


def test_plan_command_prints_every_sequence_of_a_shard(tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY_CONFIG.format(seed=3))
    printed = aquasim("dataset", "plan", "--config", config, "--shard", "1/2").stdout
    assert "1 of 3 sequences" in printed and "harbor/seq_0001" in printed and "harbor/seq_0000" not in printed


def test_a_build_of_some_scenes_draws_their_sequences_as_the_whole_config_does(tmp_path):
    """`--scenes pond,reef` keeps those scenes' sequences with the seeds, ids, splits and cameras of the whole
    config's plan (so a held-out look rebuilt alone is the one a study scored), and says so in job.json."""
    config = load_dataset_config(CONFIGS_DIR / "randomized_horizon.toml")
    whole = {p.seq_id: p for p in plan_dataset(config)}
    chosen = select_scenes(plan_dataset(config), config, ("pond", "reef"))
    assert {p.scene for p in chosen} == {"pond", "reef"} and len(chosen) == 2 * config.sequences_per_scene
    assert all(p == whole[p.seq_id] for p in chosen)
    assert select_scenes(plan_dataset(config), config, ()) == list(whole.values())
    record = build_record(config, scene_digests(config), None, ("pond",))
    assert record["only_scenes"] == ["pond"] and "only_scenes" not in build_record(config, {}, None)
    printed = aquasim("dataset", "plan", "--config", CONFIGS_DIR / "randomized_horizon.toml", "--scenes", "pond").stdout
    assert f"{config.sequences_per_scene} of {config.n_sequences} sequences" in printed
    pond = [p for p in whole.values() if p.scene == "pond"]
    assert all(
        f"{p.seq_id:22s} {p.n_frames:6d} {p.camera or 'scene':7s} {p.split:5s} {p.seed}" in printed for p in pond
    )
    one_line_error(
        aquasim_here("dataset", "build", "--config", CONFIGS_DIR / "default.toml", "--out", tmp_path / "o",
                     "--scenes", "pond,atlantis"),
        "--scenes atlantis", "not among", "harbor",
    )  # fmt: skip
    assert not (tmp_path / "o").exists()


def test_a_job_recorded_before_a_render_setting_existed_still_resumes(tmp_path):
    # job.json of an aquasim without glossy_bounces, transparent_bounces, caustics, persistent_data and sun_caustics:
    # their defaults render what that version hard-coded, so the same config resumes there.
    config = load_dataset_config(CONFIGS_DIR / "default.toml")
    record = build_record(config, scene_digests(config), None)
    older = json.loads(json.dumps(record))
    for name in (
        "glossy_bounces",
        "transparent_bounces",
        "caustics_reflective",
        "caustics_refractive",
        "persistent_data",
        "sun_caustics",
    ):
        del older["config"]["render_settings"][name]
    (tmp_path / "job.json").write_text(json.dumps(older))
    prepare_output(tmp_path, record, overwrite=False)  # no error: the same job
    assert config_from_record(older["config"], "job.json").settings == config.settings
    # A recorded value that differs from the default is still a different job.
    older["config"]["render_settings"]["max_bounces"] = 12
    (tmp_path / "job.json").write_text(json.dumps(older))
    with pytest.raises(AquaSimError, match="differs in: config"):
        prepare_output(tmp_path, record, overwrite=False)


def _write(path, text: str):
    path.write_text(text)
    return path


def test_extends_starts_from_another_config_and_replaces_only_what_the_file_gives(tmp_path):
    _write(
        tmp_path / "base.toml",
        'name = "base"\ndescription = "the base"\nseed = 5\nscenes = ["harbor", "reef"]\n'
        'sequences_per_scene = 4\nframes_per_sequence = 3\n[render]\nresolution = "64x36"\nsamples = 2\n'
        "[overrides.all.waves]\nheight_m = { log = [0.01, 0.5] }\nchoppiness = [0.2, 1.0]\n"
        "[overrides.reef.rig]\nspeed_m_s = 0.0\n",
    )
    variant = _write(
        tmp_path / "variant.toml",
        'extends = "base.toml"\nsequences_per_scene = 2\n[render]\n'
        "samples = 1\n[overrides.all.waves]\nheight_m = { mix = [0.02, [0.1, 0.2]] }\n",
    )
    config = load_dataset_config(variant)
    assert (config.name, config.description) == ("variant", "")  # a variant's identity is its own
    assert (config.seed, config.scenes, config.sequences_per_scene) == (5, ("harbor", "reef"), 2)
    assert (config.resolution, config.samples) == ((64, 36), 1)
    # a range is replaced whole, never merged with the one it replaces ({log, mix} would be no range at all)
    assert config.overrides["all"]["waves"] == {"height_m": {"mix": [0.02, [0.1, 0.2]]}, "choppiness": [0.2, 1.0]}
    assert config.overrides["reef"] == {"rig": {"speed_m_s": 0.0}}
    rebuilt = config_from_record(config.record(), "job.json")
    assert "extends" not in config.record() and plan_dataset(rebuilt) == plan_dataset(config)
    chained = _write(tmp_path / "chained.toml", 'extends = "variant.toml"\nframes_per_sequence = 2\n')
    assert load_dataset_config(chained).sequences_per_scene == 2  # a variant of a variant


@pytest.mark.parametrize(
    "extends, needles",
    [
        ('"nope.toml"', ["extends = 'nope.toml': no such file"]),
        ("3", ["extends = 3 is not allowed", "(.toml)"]),
        ('"loop.toml"', ["leads back to itself"]),
        ('"broken.toml"', ["broken.toml (extended by", "not valid TOML"]),
    ],
)
def test_a_bad_extends_is_one_line_naming_the_file(tmp_path, extends, needles):
    _write(tmp_path / "broken.toml", "scenes = [harbor\n")
    loop = _write(tmp_path / "loop.toml", f"extends = {extends}\n")
    with pytest.raises(AquaSimError) as error:
        load_dataset_config(loop)
    message = str(error.value)
    assert str(loop) in message and "\n" not in message
    assert all(needle in message for needle in needles), message


@pytest.mark.parametrize("name", available_configs())
def test_every_shipped_config_loads_and_plans(name):
    config = load_dataset_config(CONFIGS_DIR / f"{name}.toml")
    assert config.name == name and plan_dataset(config)

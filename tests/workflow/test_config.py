"""Config profiles and their validation: unknown or ill-typed keys fail with the key's path."""

from __future__ import annotations

import copy

import pytest

from reap.ch4.config import ch4_datasets, ch4_shard_episodes, ch4_shard_seed, ch4_variant_spec
from reap.ch5.config import ch5_tune_spec, ch5_tuned_variants, ch5_variant_spec
from reap.ch6.config import ch6_approach_spec, ch6_shard_spirals
from reap.ch7a.config import ch7a_pipeline_spec
from reap.chapters import VARIANT_MAPS, load_and_validate
from reap.core.config import ConfigError, split_evenly

from conftest import PROFILES, SCHEMA
from conftest import profile_config as load  # a profile's file as the workflow reads it

# The only leaves allowed to differ between profiles: sizes (and the threads to run them).
SIZE_KEYS = {
    "seeds",  # the smoke profile trains one seed, the others three
    "ch7a.data.source",  # the smoke profile generates its demonstrations: CI never touches the network
    "ch5.scaling.variants",  # how many curves the scaling study draws (smoke: one)
    "ch4.probe.variants",  # how many variants the pre-training probe measures (smoke: one pair)
    "device",  # where models run (paper: auto), not what they compute
    "ch4.data.expert_episodes",
    "ch4.data.random_episodes",
    "ch4.data.shards",
    "ch4.train.epochs.random_vae",
    "ch4.train.epochs.expert_vae",
    "ch4.train.epochs.joint",
    "ch4.train.threads",
    "ch4.eval.episodes",
    "tune.ch4.n_trials",
    "tune.ch4.trial_epochs.random_vae",
    "tune.ch4.trial_epochs.expert_vae",
    "tune.ch4.trial_epochs.joint",
    "tune.rollout.episodes",
    "tune.ch5.n_trials",
    "tune.ch5.trial_epochs",
    "ch5.data.shards",
    "ch5.data.episodes_per_shard",
    "ch5.data.offsets_per_demo",
    *[f"ch5.variants.{v}.train.epochs" for v in ("VanillaBeT", "ConvBeT", "ConvVQBeT", "ConvDP", "ConvVQDP")],
    "ch5.scaling.demonstrations",
    "ch5.scaling.shards",
    "ch5.scaling.episodes_per_shard",
    "ch5.train.epochs",
    "ch5.train.val_action_windows",
    "ch5.eval.trials",
    "ch5.eval.max_seconds",
    "ch5.eval.num_inference_steps",
    "tune.ch6.n_trials",
    "tune.ch6.trial_epochs",
    "ch6.data.spirals",
    "ch6.data.pairs_per_spiral",
    "ch6.data.shards",
    "ch6.data.detection_images",
    "ch6.train.batch_size",
    "ch6.train.epochs",
    "ch6.train.max_train_windows",
    "ch6.eval.trials",
    "ch6.eval.max_servo_seconds",
    "ch6.envelope.dxy_mm",  # the grid: how fine, how far
    "ch6.envelope.dz_mm",
    "ch6.envelope.trials",
    "ch7a.data.demos",
    "ch7a.data.image_size",
    "ch7a.train.epochs",
    "ch7a.eval.episodes",
    "ch7a.train.val_action_windows",
    "tune.ch7a.n_trials",
    "tune.ch7a.trial_epochs",
    "ch7a.eval.horizon",
    "ch7a.eval.num_inference_steps",
    "ch7a.pipelines.DP.train.epochs",
    "ch7a.pipelines.ModifiedDP.train.epochs",
    # The learning rate follows the optimiser steps a profile takes: the recipes' 1e-4 for the
    # paper profile's, 1e-3 for the few hundred of the smaller ones (config/config.yaml).
    "ch7a.train.lr",
    "ch7b.train.lr",
    "ch7b.train.batch_size",
    # the smoke profile builds the bundles (a user opts in elsewhere), each parity record shorter
    "bundle.enabled",
    "bundle.parity_seconds",  # the default profile's one epoch takes twice the updates at 16
    "ch7b.data.demos",
    "ch7b.data.shards",
    "ch7b.data.offsets_per_demo",
    "ch7b.train.epochs",
    "ch7b.train.val_action_windows",
    "ch7b.eval.trials",
    "ch7b.eval.max_seconds",
    "ch7b.eval.num_inference_steps",
    # the smoke profile trains each goal mode once, not every pipeline in every mode
    *[f"ch7b.pipelines.{p}.modes" for p in ("DPWithoutFrames", "DP", "ModifiedDP")],
    # fewer tasks is less data: the default profile builds Lift only, Fig 7.9 on it
    "ch7a.tasks",
    "ch7a.figure.sequence_task",
    # Diffusion Policy's target: epsilon (the thesis's) for the paper profile's tens of thousands
    # of steps, the clean chunk for the few hundred of the others (README, "Diffusion Policy's target")
    *[f"ch5.variants.{v}.head.prediction_type" for v in ("ConvDP", "ConvVQDP")],
    *[f"ch7a.pipelines.{p}.head.prediction_type" for p in ("DP", "ModifiedDP")],
    *[f"ch7b.pipelines.{p}.head.prediction_type" for p in ("DPWithoutFrames", "DP", "ModifiedDP")],
    # Chapter 7a's DP encoder: diffusion_policy's GroupNorm for the paper profile, BatchNorm (as
    # BeT's) for the few hundred steps of the others (README, chapter 7a "Sizes")
    "ch7a.pipelines.DP.encoder.norm",
    # Network sizes: the thesis's at the paper profile, smaller where a CPU must train them.
    *[f"ch5.variants.{v}.head.down_dims" for v in ("ConvDP", "ConvVQDP")],
    *[f"ch7b.pipelines.{p}.head.down_dims" for p in ("DPWithoutFrames", "DP", "ModifiedDP")],
    *[f"ch7b.pipelines.{p}.encoder.width" for p in ("DPWithoutFrames", "DP")],
    "ch7b.pipelines.ModifiedDP.encoder.resnet_width",
    # Evaluation rounds (reap.core.rounds): their size and cap are sizes like the scenes.
    *[
        f"{ch}.eval.adaptive.{key}"
        for ch in ("ch4", "ch5", "ch6", "ch7a", "ch7b")
        for key in ("round_scenes", "max_rounds")
    ],
    "ch6.approaches.vq-rec.model.decoder.hidden",
    "ch6.approaches.vq-rec.model.vq.codebook_size",
    "ch6.approaches.vq-norec.model.decoder.hidden",
    "ch6.approaches.vq-norec.model.vq.codebook_size",
    "ch6.approaches.cnn-c2f.model.cnn.channels",
    "ch6.approaches.cnn-c2f.model.cnn.hidden",
    "ch6.approaches.yolo-vs.train.epochs",
    *(
        f"ch4.variants.{approach}-{randomisation}-depth.train.epochs.joint"
        for approach in ("expert_only", "random_expert")
        for randomisation in ("partial", "full")
    ),
}


def leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from leaves(value, f"{prefix}.{key}" if prefix else str(key))
    else:
        yield prefix, tree


def errors_of(config) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_and_validate(config, SCHEMA)
    return info.value.errors


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_profiles_are_valid(name):
    config = load_and_validate(load(name), SCHEMA)
    assert len(config["ch4"]["variants"]) == (4 if name == "smoke" else 8)  # smoke: one of each code path
    assert config["seeds"] == ([0] if name == "smoke" else [0, 1, 2])


def test_profiles_differ_only_in_sizes():
    # A profile may leave variants out (null entries of reap.chapters.VARIANT_MAPS; the smoke
    # profile keeps one of each code path); the paper profile keeps all, and every key a
    # profile keeps differs from config.yaml's in sizes only.
    default = dict(leaves(load("default")))
    for name in ("smoke", "paper"):
        other = dict(leaves(load(name)))
        left_out = default.keys() - other.keys()
        assert other.keys() <= default.keys() and not (name == "paper" and left_out), (
            name,
            other.keys() - default.keys(),
        )
        assert all(any(key.startswith(f"{m}.") for m in VARIANT_MAPS) for key in left_out), (name, left_out)
        differing = {k for k in other if default[k] != other[k]}
        assert differing <= SIZE_KEYS, (name, differing - SIZE_KEYS)


def test_a_profile_leaves_a_variant_out_with_null_and_null_stays_a_value_elsewhere():
    config = load("default")
    config["ch4"]["variants"]["expert_only-full-depth"] = None
    config["tune"]["ch5"]["space"]["VanillaBeT"] = None
    checked = load_and_validate(config, SCHEMA)
    assert "expert_only-full-depth" not in checked["ch4"]["variants"] and len(checked["ch4"]["variants"]) == 7
    assert sorted(checked["tune"]["ch5"]["space"]) == ["ConvBeT", "ConvVQBeT"]
    assert checked["mlflow"]["tracking_uri"] is None and checked["tune"]["storage"] is None
    # outside those mappings null is still checked as a value
    config["ch4"]["train"] = None
    assert any(e.startswith("ch4.train") for e in errors_of(config))


def test_profile_sizes_grow():
    smoke, default, paper = (load(n)["ch4"] for n in ("smoke", "default", "paper"))
    for key in ("expert_episodes", "random_episodes"):
        assert smoke["data"][key] < default["data"][key] < paper["data"][key]
    assert smoke["eval"]["episodes"] < default["eval"]["episodes"] < paper["eval"]["episodes"] == 50


def test_ch5_profile_sizes_grow():
    smoke, default, paper = (load(n)["ch5"] for n in ("smoke", "default", "paper"))
    demos = [c["data"]["shards"] * c["data"]["episodes_per_shard"] for c in (smoke, default, paper)]
    assert demos[0] < demos[1] < demos[2] == 400  # the thesis's 400 demonstrations
    assert smoke["eval"]["trials"] < default["eval"]["trials"] < paper["eval"]["trials"] == 50
    assert paper["eval"]["max_seconds"] == 30 and paper["eval"]["num_inference_steps"] is None
    assert list(paper["variants"]) == list(default["variants"]) and len(paper["variants"]) == 8


def test_ch5_cross_key_checks():
    config = load("smoke")
    config["ch5"]["figure"]["vq_variant"] = "ConvVQMLP"
    config["tune"]["ch5"]["space"]["ConvNope"] = {"head.n_bins": {"type": "int", "low": 8, "high": 16}}
    config["ch5"]["variants"]["ConvDense"]["head"] = "transformer"
    config["ch5"]["variants"]["ConvVQDense"]["bottleneck"] = {"type": "vq", "codebook": 64}
    config["tune"]["rollout"]["episode_seed"] = config["ch5"]["eval"]["eval_seed"]
    errors = errors_of(config)
    assert "ch5.figure.vq_variant: 'ConvVQMLP' is not a key of ch5.variants" in errors
    assert "tune.ch5.space.ConvNope: not a key of ch5.variants" in errors
    assert any(e.startswith("ch5.variants.ConvDense: head type must be one of") for e in errors), errors
    assert any(e.startswith("ch5.variants.ConvVQDense: unknown bottleneck (vq) keys: ['codebook']") for e in errors), (
        errors
    )
    assert any(e.startswith("tune.rollout.episode_seed: equals ch5.eval.eval_seed") for e in errors)


def test_ch5_schema_errors_name_their_keys():
    config = load("smoke")
    config["ch5"]["train"]["dropout"] = 0.1
    config["ch5"]["data"]["mockups"] = [1, 5]
    del config["ch5"]["variants"]["ConvVQDP"]["head"]
    errors = errors_of(config)
    assert "ch5.train.dropout: unknown key" in errors
    assert any(e.startswith("ch5.data.mockups[1]: 5 is not one of") for e in errors), errors
    assert "ch5.variants.ConvVQDP.head: required key is missing" in errors


def test_ch5_train_device_is_refused_as_the_top_level_device_says_where_models_run():
    """Not a training setting: in the spec it would retrain every model when changed, to no effect."""
    from reap.ch5.spec import resolve_train_spec

    config = load("smoke")
    config["ch5"]["train"]["device"] = "cuda"
    config["ch5"]["variants"]["ConvVQDP"]["train"]["device"] = "cpu"
    errors = errors_of(config)
    assert any(e.startswith("ch5.train.device: not a training setting") for e in errors), errors
    assert any(e.startswith("ch5.variants.ConvVQDP.train.device: not a training setting") for e in errors), errors
    spec = ch5_variant_spec(load_and_validate(load("smoke"), SCHEMA), "ConvDense")
    assert "device" not in spec["train"] and "device" not in resolve_train_spec("ConvDense", spec, 0)["train"]
    with pytest.raises(ValueError, match="spec.train.device: not a training setting"):
        resolve_train_spec("ConvDense", {"train": {"device": "cpu"}}, 0)


def test_ch5_variant_spec_holds_only_that_variant():
    config = load_and_validate(load("smoke"), SCHEMA)
    spec = ch5_variant_spec(config, "ConvVQDense")
    assert spec == {
        "model": {"encoder": {"type": "conv_residual"}, "bottleneck": {"type": "vq"}, "head": {"type": "dense"}},
        "train": config["ch5"]["train"],
    }
    assert "resnet18_weights" not in ch5_variant_spec(config, "VanillaBeT")["model"]
    config["ch5"]["resnet18_weights"] = "/weights/resnet18.pth"
    assert ch5_variant_spec(config, "VanillaBeT")["model"]["resnet18_weights"] == "/weights/resnet18.pth"
    assert "resnet18_weights" not in ch5_variant_spec(config, "ConvVQDP")["model"]
    assert ch5_tune_spec(config, "VanillaBeT")["train"]["epochs"] == config["tune"]["ch5"]["trial_epochs"]
    assert ch5_tuned_variants(config) == ["VanillaBeT"]  # the smoke profile's one study
    assert ch5_tuned_variants(load_and_validate(load("default"), SCHEMA)) == ["VanillaBeT", "ConvBeT", "ConvVQBeT"]
    config["tune"]["enabled"] = False
    assert ch5_tuned_variants(config) == []


def test_ch5_new_composition_from_config_is_accepted():
    config = load("smoke")
    config["ch5"]["variants"]["ConvVEBeT"] = {
        "encoder": "conv_residual",
        "bottleneck": "variational",
        "head": {"type": "bet", "n_bins": 16},
    }
    config = load_and_validate(config, SCHEMA)
    from reap.ch5.models import variant_spec

    spec = variant_spec("ConvVEBeT", ch5_variant_spec(config, "ConvVEBeT")["model"])
    assert (spec["bottleneck"]["type"], spec["head"]["type"], spec["head"]["n_bins"]) == ("variational", "bet", 16)


def test_ch6_paper_profile_is_the_thesis_scale():
    ch6 = load("paper")["ch6"]
    assert (ch6["data"]["spirals"], ch6["data"]["pairs_per_spiral"]) == (17, 981)  # ~16,680 pairs
    assert ch6["eval"]["trials"] == 50 and ch6["data"]["detection_images"] == 200
    assert ch6["approaches"]["vq-rec"]["model"] == {"decoder": {"hidden": [1024, 1024]}, "vq": {"codebook_size": 1024}}
    smoke, default = load("smoke")["ch6"], load("default")["ch6"]
    assert smoke["eval"]["trials"] < default["eval"]["trials"] < ch6["eval"]["trials"]


def test_ch6_specs_are_checked_by_the_training_code():
    config = load("smoke")
    config["ch6"]["approaches"]["vq-norec"]["loss"] = {"lambda_rec": 0.5}
    config["ch6"]["approaches"]["cnn-c2f"]["model"] = {"vq": {"codebook_size": 8}}
    config["ch6"]["approaches"]["yolo-vs"]["train"] = {"max_train_windows": 10}
    config["tune"]["ch6"]["space"]["cnn-c2f"] = {"loss.beta": {"type": "float", "low": 0.1, "high": 1.0}}
    config["ch6"]["data"]["shards"] = 9
    config["ch6"]["figure"]["seed"] = 7
    errors = errors_of(config)
    assert any(e.startswith("ch6.approaches.vq-norec: loss.lambda_rec applies to vq-rec only") for e in errors), errors
    assert any(e.startswith("ch6.approaches.cnn-c2f: unknown keys for a cnn spec: ['vq']") for e in errors), errors
    assert any(e.startswith("ch6.approaches.yolo-vs: unknown keys in spec.train") for e in errors), errors
    assert any(e.startswith("tune.ch6.space.cnn-c2f: loss.beta has no effect") for e in errors), errors
    assert "ch6.data.shards: 9 shards but only 4 spirals (every shard needs at least one)" in errors
    assert "ch6.figure.seed: 7 is not one of seeds [0]" in errors


def test_ch6_approach_specs_and_spiral_shards():
    config = load_and_validate(load("default"), SCHEMA)
    vq = ch6_approach_spec(config, "vq-rec")
    assert vq["train"] == config["ch6"]["train"] and vq["model"]["vq"]["codebook_size"] == 256
    detector = ch6_approach_spec(config, "yolo-vs")
    assert detector["train"] == {"epochs": 40}  # the detector keeps its own defaults otherwise
    shards = [ch6_shard_spirals(config, i) for i in range(config["ch6"]["data"]["shards"])]
    assert sum(shards, []) == list(range(config["ch6"]["data"]["spirals"]))


def test_every_variant_combination_present():
    combos = {
        (v["approach"], v["randomisation"], v["observation"]) for v in load("default")["ch4"]["variants"].values()
    }
    assert len(combos) == 8


def test_unknown_key_names_its_path():
    config = load("smoke")
    config["ch4"]["trian"] = {"lr": 0.1}
    config["ch4"]["train"]["epochs"]["jiont"] = 3
    errors = errors_of(config)
    assert "ch4.trian: unknown key" in errors
    assert "ch4.train.epochs.jiont: unknown key" in errors


def test_wrong_type_names_its_path():
    config = load("smoke")
    config["ch4"]["train"]["lr"] = "abc"
    config["seeds"] = [0, "one"]
    errors = errors_of(config)
    assert "ch4.train.lr: 'abc' is not of type 'number'" in errors
    assert "seeds[1]: 'one' is not of type 'integer'" in errors


def test_missing_key_and_bad_enum():
    config = load("smoke")
    del config["ch4"]["eval"]["episodes"]
    config["ch4"]["variants"]["expert_only-full-gray"]["approach"] = "random_only"
    errors = errors_of(config)
    assert "ch4.eval.episodes: required key is missing" in errors
    assert any(e.startswith("ch4.variants.expert_only-full-gray.approach: 'random_only' is not one of") for e in errors)


def test_minimums():
    config = load("smoke")
    config["ch4"]["eval"]["episodes"] = 0
    config["ch4"]["train"]["lr"] = 0
    errors = errors_of(config)
    assert any(e.startswith("ch4.eval.episodes: 0 is less than the minimum") for e in errors)
    assert any(e.startswith("ch4.train.lr:") for e in errors)


def test_ch7a_keys_are_checked_by_name():
    config = load("smoke")
    config["ch7a"]["data"]["source"] = "ftp"
    config["ch7a"]["tasks"] = ["lift", "transport"]
    errors = errors_of(config)
    assert any(e.startswith("ch7a.data.source: 'ftp' is not one of") for e in errors)
    assert any(e.startswith("ch7a.tasks[1]: 'transport' is not one of") for e in errors)
    config = load("smoke")
    config["ch7a"]["tasks"] = ["lift"]
    config["ch7a"]["data"]["expected_sha256"] = {"square": "0" * 64}
    assert "ch7a.data.expected_sha256.square: 'square' is not in ch7a.tasks" in errors_of(config)
    config = load("smoke")
    config["ch7a"]["pipelines"]["BeT"]["encoder"]["type"] = "vit"
    assert any(e.startswith("ch7a.pipelines.BeT.encoder.type: 'vit' is not one of") for e in errors_of(config))
    config = load("smoke")
    config["ch7a"]["pipelines"]["ModifiedDP"]["head"]["pred_horizonn"] = 16
    errors = errors_of(config)
    assert any(
        e.startswith("ch7a.pipelines.ModifiedDP.head.pred_horizonn: not a parameter of diffusion") for e in errors
    )


def test_an_encoder_width_is_checked_before_any_job_runs():
    config = load("default")
    config["ch7b"]["pipelines"]["DP"]["encoder"]["widht"] = 16
    assert any(e.startswith("ch7b.pipelines.DP.encoder.widht: not a parameter of resnet18") for e in errors_of(config))
    config = load("default")
    config["ch7b"]["pipelines"]["ModifiedDP"]["encoder"]["resnet_width"] = 24
    config["ch7a"]["pipelines"]["DP"]["encoder"]["width"] = 0
    errors = errors_of(config)
    assert any(
        e.startswith("ch7b.pipelines.ModifiedDP.encoder.resnet_width: 24 is not a multiple of 16") for e in errors
    )
    assert any(e.startswith("ch7a.pipelines.DP.encoder.width: 0 is less than the minimum of 16") for e in errors)


def test_a_bad_diffusion_target_or_clip_is_named_in_every_chapter():
    config = load("smoke")
    config["ch5"]["variants"]["ConvVQDP"]["head"]["prediction_type"] = "noise"
    config["ch7a"]["pipelines"]["ModifiedDP"]["head"]["clip_sample_range"] = -1
    config["ch7b"]["pipelines"]["ModifiedDP"]["head"]["prediction_type"] = "x0"
    errors = errors_of(config)
    assert any(e.startswith("ch5.variants.ConvVQDP: diffusion head prediction_type: 'noise'") for e in errors), errors
    assert any(e.startswith("ch7a.pipelines.ModifiedDP.head.clip_sample_range:") for e in errors), errors
    assert any(e.startswith("ch7b.pipelines.ModifiedDP.head.prediction_type: 'x0'") for e in errors), errors


def test_a_ch7a_pipeline_trains_with_its_own_overrides_of_the_shared_settings():
    config = load("smoke")
    config["ch7a"]["pipelines"]["ModifiedDP"]["train"] = {"epochs": 9, "lr": 3.0e-3}
    dp, bet = ch7a_pipeline_spec(config, "ModifiedDP"), ch7a_pipeline_spec(config, "BeT")
    assert (dp["train"]["epochs"], dp["train"]["lr"]) == (9, 3.0e-3)
    assert dp["train"]["batch_size"] == bet["train"]["batch_size"] == config["ch7a"]["train"]["batch_size"]
    assert bet["train"] == config["ch7a"]["train"] and set(dp["model"]) == {"encoder", "head"}
    config["ch7a"]["pipelines"]["ModifiedDP"]["train"] = {"epoch": 9}
    assert "ch7a.pipelines.ModifiedDP.train.epoch: unknown key" in errors_of(config)


def test_ch7a_figure_keys_are_checked_against_the_pipelines_and_tasks():
    config = load("smoke")
    config["ch7a"]["figure"]["pipeline"] = "BeT"  # a ResNet18 pipeline has no slots
    assert "ch7a.figure.pipeline: 'BeT' has no RepL encoder, so no slots to draw" in errors_of(config)
    config = load("smoke")
    config["ch7a"]["figure"]["slot"] = 4
    assert "ch7a.figure.slot: 4 but ModifiedDP has 4 slots" in errors_of(config)
    config = load("smoke")
    config["ch7a"]["tasks"], config["ch7a"]["figure"]["sequence_task"] = ["lift"], "square"
    assert "ch7a.figure.sequence_task: 'square' is not in ch7a.tasks" in errors_of(config)
    config = load("smoke")
    config["ch7a"]["figure"]["seed"] = 7
    assert "ch7a.figure.seed: 7 is not in seeds" in errors_of(config)


def test_ch7b_keys_are_checked_by_name():
    config = load("smoke")
    config["ch7b"]["pipelines"]["DP"]["modes"] = ["drawn", "arrow"]
    assert any(e.startswith("ch7b.pipelines.DP.modes[1]: 'arrow' is not one of") for e in errors_of(config))
    config = load("smoke")
    config["ch7b"]["tracker"]["rate_hz"] = 20
    config["ch7b"]["data"]["shards"] = 5
    errors = errors_of(config)
    assert "ch7b.tracker.rate_hz: 20 is not a multiple of the 3 Hz control rate" in errors
    assert "ch7b.data.shards: 5 shards for 2 demonstrations" in errors
    config = load("smoke")
    config["ch7b"]["pipelines"]["DP"]["frames"] = "video"
    assert any(e.startswith("ch7b.pipelines.DP.frames: 'video' is not one of") for e in errors_of(config))
    config = load("smoke")
    config["ch7b"]["pipelines"]["DP"]["modes"] = ["map", "map"]
    assert "ch7b.pipelines.DP.modes: a goal mode is listed twice" in errors_of(config)


def test_bundle_policies_are_checked_by_name():
    config = load("default")  # every chapter-5 row
    config["ch5"]["variants"]["ConvBeT"]["head"] = {"type": "bet", "sample": True}
    config["ch5"]["variants"]["ConvDP"]["head"] = {"type": "diffusion", "sampler": "ddpm"}
    config["bundle"]["policies"] = [
        "ch5/ConvBeT/seed0", "ch5/Nope/seed1", "ch7a/BeT/seed0", "ch5/ConvDense/seed9", "ch6/yolo-vs/seed0",
        "ch5/ConvDP/seed0", "ch6/vq-norec/seed0", "ch5/ConvVQBeT/seed0", "ch4/random_expert-full-gray/seed0",
    ]  # fmt: skip
    errors = errors_of(config)
    assert any(e.startswith("bundle.policies[0]: 'ch5/ConvBeT/seed0': its BeT head samples its bins") for e in errors)
    assert "bundle.policies[1]: 'ch5/Nope/seed1': 'Nope' is not in ch5.variants" in errors
    assert "bundle.policies[2]: 'ch7a/BeT/seed0': bundles are built for ch4, ch5, ch6 so far" in errors
    assert "bundle.policies[3]: 'ch5/ConvDense/seed9': seed 9 is not in seeds" in errors
    assert any(e.startswith("bundle.policies[4]: 'ch6/yolo-vs/seed0': chapter 6's bundles hold") for e in errors)
    assert any(e.startswith("bundle.policies[5]: 'ch5/ConvDP/seed0': its 'ddpm' sampler") for e in errors)
    assert not [
        e for e in errors if e.split(":")[0] in ("bundle.policies[6]", "bundle.policies[7]", "bundle.policies[8]")
    ]
    config = load("smoke")
    config["bundle"]["policies"] = ["ConvVQDense"]
    assert any(e.startswith("bundle.policies[0]: 'ConvVQDense' does not match") for e in errors_of(config))


def test_ch7b_slot_figures_need_a_repl_pipeline_with_a_drawn_or_coords_run():
    config = load("smoke")
    config["ch7b"]["figure"]["pipeline"] = "DP"
    assert "ch7b.figure.pipeline: 'DP' has no RepL encoder, so no slots to draw" in errors_of(config)
    config = load("smoke")
    config["ch7b"]["pipelines"]["ModifiedDP"]["modes"] = ["map"]
    assert "ch7b.figure.pipeline: 'ModifiedDP' is trained with neither goal mode drawn nor coords" in errors_of(config)
    config = load("smoke")
    config["ch7b"]["figure"]["slot"], config["ch7b"]["figure"]["seed"] = 3, 9
    errors = errors_of(config)
    assert (
        "ch7b.figure.slot: 3 but ModifiedDP has 3 slots" in errors and "ch7b.figure.seed: 9 is not in seeds" in errors
    )
    config = load("smoke")
    del config["ch7b"]["figure"]["top_k"]
    assert any("ch7b.figure" in e and "top_k" in e for e in errors_of(config))


def test_ch7b_specs_carry_the_goal_mode_and_the_profile_sizes_grow():
    from reap.ch7b.config import ch7b_pipeline_spec, ch7b_runs

    config = load("default")
    assert len(ch7b_runs(config)) == 8  # Tables 7.2 and 7.3: 3 + 3 + 2 (pipeline, goal mode) runs
    spec = ch7b_pipeline_spec(config, "DPWithoutFrames", "coords")
    assert spec["model"]["goal"]["mode"] == "coords" and spec["model"]["frames"] == "blank"
    assert spec["model"]["encoder"]["type"] == "resnet18" and "modes" not in spec["model"]
    smoke, default, paper = (load(n)["ch7b"] for n in ("smoke", "default", "paper"))
    for section, key in (("data", "demos"), ("eval", "trials")):
        assert smoke[section][key] < default[section][key] < paper[section][key], key
    assert smoke["train"]["epochs"] <= default["train"]["epochs"] < paper["train"]["epochs"]
    assert paper["data"]["demos"] == 200 and paper["eval"]["trials"] == 40


def test_ch7a_profile_sizes_grow():
    smoke, default, paper = (load(n)["ch7a"] for n in ("smoke", "default", "paper"))
    for section, key in (("data", "demos"), ("train", "epochs"), ("eval", "episodes")):
        assert smoke[section][key] < default[section][key] < paper[section][key], key
    assert paper["data"]["demos"] == 200 and paper["eval"]["episodes"] == 50 and paper["data"]["image_size"] == 84
    assert paper["tasks"] == ["lift", "can", "square"] and paper["eval"]["horizon"] == 400


def test_variant_override_is_checked_too():
    config = load("smoke")
    config["ch4"]["variants"]["expert_only-full-gray"]["train"] = {"latent_dim": "big", "dropout": 0.1}
    errors = errors_of(config)
    assert "ch4.variants.expert_only-full-gray.train.latent_dim: 'big' is not of type 'integer'" in errors
    assert "ch4.variants.expert_only-full-gray.train.dropout: unknown key" in errors


def test_cross_key_checks():
    config = load("smoke")
    config["ch4"]["figure"]["variant"] = "nope"
    config["ch4"]["data"]["shards"] = 10
    config["ch4"]["data"]["expert_episodes"] = 6
    config["ch4"]["variants"]["expert_only-full-gray"]["randomisation"] = "partial"
    errors = errors_of(config)
    assert "ch4.figure.variant: 'nope' is not a key of ch4.variants" in errors
    assert any(e.startswith("ch4.data.shards: 10 shards but only 6 expert episodes") for e in errors)
    assert "ch4.variants.expert_only-full-gray.randomisation: 'partial' contradicts the variant name" in errors


def test_error_message_lists_every_problem():
    config = load("smoke")
    config["ch4"]["trian"] = 1
    config["ch4"]["train"]["lr"] = "abc"
    with pytest.raises(ConfigError, match=r"(?s)ch4\.train\.lr: .*ch4\.trian: unknown key"):
        load_and_validate(config, SCHEMA)


def test_validation_does_not_mutate_input():
    config = load("smoke")
    before = copy.deepcopy(config)
    load_and_validate(config, SCHEMA)
    assert config == before


def test_variant_spec():
    config = load_and_validate(load("smoke"), SCHEMA)
    spec = ch4_variant_spec(config, "expert_only-full-gray")
    assert spec == {
        "approach": "expert_only",
        "observation": "gray",
        "pretrain_random": False,
        "randomisation": "full",
        "train": config["ch4"]["train"],
    }
    # a variant's own train entry overrides the shared one, key by key
    depth = ch4_variant_spec(config, "random_expert-full-depth")
    assert depth["train"]["epochs"] == {**config["ch4"]["train"]["epochs"], "joint": 6}
    assert {k: v for k, v in depth["train"].items() if k != "epochs"} == {
        k: v for k, v in config["ch4"]["train"].items() if k != "epochs"
    }
    assert ch4_variant_spec(config, "random_expert-partial-gray")["pretrain_random"] is True


def test_variant_override_changes_only_that_variant():
    config = load("smoke")
    before = {v: ch4_variant_spec(config, v) for v in config["ch4"]["variants"]}
    config["ch4"]["variants"]["random_expert-full-gray"]["train"] = {"epochs": {"joint": 7}}
    config = load_and_validate(config, SCHEMA)
    after = {v: ch4_variant_spec(config, v) for v in config["ch4"]["variants"]}
    changed = {v for v in before if before[v] != after[v]}
    assert changed == {"random_expert-full-gray"}
    epochs = after["random_expert-full-gray"]["train"]["epochs"]
    assert (
        epochs["joint"] == 7
        and epochs["expert_vae"] == before["random_expert-full-gray"]["train"]["epochs"]["expert_vae"]
    )


def test_shards():
    assert split_evenly(10, 4) == [3, 3, 2, 2]
    assert sum(split_evenly(500, 20)) == 500
    config = load("default")
    n = config["ch4"]["data"]["shards"]
    assert sum(ch4_shard_episodes(config, "expert", i) for i in range(n)) == config["ch4"]["data"]["expert_episodes"]
    seeds = {
        ch4_shard_seed(config, r, k, i) for r in ("partial", "full") for k in ("expert", "random") for i in range(n)
    }
    assert len(seeds) == 4 * n  # independent streams
    assert ch4_shard_seed(config, "full", "random", 1) == ch4_shard_seed(load("default"), "full", "random", 1)
    assert all(0 <= s < 2**31 for s in seeds)


def test_command_line_strings_are_coerced_where_they_parse():
    config = load("smoke")
    config["ch4"]["eval"]["episodes"] = "2"
    config["ch4"]["train"]["lr"] = "1e-3"
    config["ch4"]["train"]["hidden"] = ["64", "32"]
    config["seeds"] = ["0", "1", "2"]
    config["ch4"]["variants"]["expert_only-full-gray"]["train"] = {"epochs": {"joint": "3"}}
    out = load_and_validate(config, SCHEMA)
    assert out["ch4"]["eval"]["episodes"] == 2 and out["ch4"]["train"]["lr"] == 1e-3
    assert out["ch4"]["train"]["hidden"] == [64, 32] and out["seeds"] == [0, 1, 2]
    assert out["ch4"]["variants"]["expert_only-full-gray"]["train"]["epochs"]["joint"] == 3
    assert out["mlflow"]["tracking_uri"] is None
    config["ch4"]["eval"]["episodes"] = "2.5"
    assert "ch4.eval.episodes: '2.5' is not of type 'integer'" in errors_of(config)


def test_datasets_needed():
    config = load("smoke")
    assert ch4_datasets(config) == [
        ("partial", "expert"),
        ("partial", "random"),
        ("full", "expert"),
        ("full", "random"),
    ]
    config["ch4"]["variants"] = {
        k: v for k, v in config["ch4"]["variants"].items() if not k.startswith("random_expert-full")
    }
    assert ("full", "random") not in ch4_datasets(config) and ("full", "expert") in ch4_datasets(config)


def test_ch6_envelope_and_baselines_are_checked():
    config = load("smoke")
    config["ch6"]["envelope"]["dz_mm"] = [1, 2]
    config["ch6"]["baselines"] = ["oracle"]
    errors = errors_of(config)
    assert any(e.startswith("ch6.envelope.dz_mm: [1, 2] does not contain") for e in errors), errors
    assert any(e.startswith("ch6.baselines[0]: 'oracle' is not one of") for e in errors), errors

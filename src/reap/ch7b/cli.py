"""`reap ch7b-*`: chapter 7b (goal-conditioned mushroom picking): demonstrations, training,
rollouts, Tables 7.2 and 7.3 and the figures.

Every subcommand ends with one summary line on stderr, so a Snakemake log shows at a
glance what a job did.
"""

from __future__ import annotations

import json

from reap.core.cli import ROUND_ARGS, arg, command, figure_files, round_plan_arg, say


def _scene_and_tracker(args):
    from reap.ch7b.data import TrackerConfig
    from reap.ch7b.scene import GoalSceneConfig

    scene = json.loads(args.scene)
    scene["neighbour_distance"] = tuple(scene["neighbour_distance"])
    return GoalSceneConfig(**scene), TrackerConfig(**json.loads(args.tracker))


def _ch7b_data(args) -> None:
    from reap.ch7b.data import generate_ch7b_shard

    scene, tracker = _scene_and_tracker(args)
    s = generate_ch7b_shard(
        args.demos, args.seed, args.out, scene=scene, tracker=tracker, offsets_per_demo=args.offsets_per_demo
    )
    drift = sum(s["drift_px"]) / max(len(s["drift_px"]), 1)
    say(
        f"ch7b-data seed {args.seed}: {s['successes']}/{s['episodes']} demonstrations picked the target "
        f"({s['failed']} left out), {s['trajectories']} trajectories, {s['samples']} steps, tracker drift "
        f"{drift:.1f} px on average, lost by the end in {s['tracking_lost']}, {s['wall_seconds']:.0f} s -> {args.out}"
    )


def _ch7b_train(args) -> None:
    from reap.ch7b.train import train_ch7b_pipeline

    m = train_ch7b_pipeline(args.pipeline, json.loads(args.spec), args.shards, args.seed, args.out_dir)
    last = m["epochs"][-1] if m["epochs"] else {}
    say(
        f"ch7b-train {args.pipeline} ({m['spec']['model']['goal']['mode']}) seed {args.seed}: "
        f"{len(m['epochs'])} epoch(s), train loss {last.get('train_loss', float('nan')):.4g}, "
        f"val loss {last.get('val_loss', float('nan')):.4g}, {m['data']['train_windows']} windows, "
        f"{m['parameters']:,} parameters, {m['seconds']:.0f} s -> {m['model_path']}"
    )


def _ch7b_evaluate(args) -> None:
    from reap.ch7b.evaluate import evaluate_ch7b

    scene, tracker = _scene_and_tracker(args)
    r = evaluate_ch7b(
        args.model, args.out, args.trace, trials=args.trials, episode_seed=args.episode_seed,
        max_seconds=args.max_seconds, tracker_hz=args.tracker_hz, num_inference_steps=args.num_inference_steps,
        scene=scene, tracker=tracker, goal_pixel=args.goal_pixel, first_trial=args.first_scene,
        round_index=args.round, plan=round_plan_arg(args),
    )  # fmt: skip
    counts = {o: r["outcomes"].count(o) for o in ("picked", "wrong mushroom", "missed")}
    say(
        f"ch7b-evaluate {r['variant']} seed {r['seed']}: {counts['picked']}/{r['trials']} picked the target, "
        f"{counts['wrong mushroom']} the wrong mushroom, {counts['missed']} missed, {r['wall_seconds']:.0f} s -> {args.out}"
    )


def _ch7b_readout(args) -> None:
    import torch

    from reap.ch7b.readout import write_goal_readout

    torch.set_num_threads(1)  # one core a job, as the rule asks
    r = write_goal_readout(args.model, args.shards, args.out, valid_fraction=args.valid_fraction)
    px, act = r["target_pixel_r2"], r["action_r2"]
    say(
        f"ch7b-readout {r['variant']} seed {r['seed']}: held-out R^2 of the target pixel from the embedding "
        f"x {px['x']:.2f}, y {px['y']:.2f}; of the action v_x {act['v_x']:.2f}, v_y {act['v_y']:.2f} -> {args.out}"
    )
    if (slots := r["slot_attention"]) is not None:
        say(
            f"  slots' mass on the target's patch {', '.join(f'{v:.4f}' for v in slots['slot_mass_share_on_target'])} "
            f"(uniform {slots['uniform_share']:.4f}); patch marginal there {slots['patch_marginal_on_target_vs_uniform']:.2f}x "
            f"uniform; nearest slot {slots['nearest_slot_to_target']:.2f} from the target"
        )


def _ch7b_tables(args) -> None:
    from reap.ch7b.analysis import make_tables

    rows, pairs = make_tables(args.evals, args.out_csv, args.out_pairs_csv, args.out_md, args.readouts)
    say(f"ch7b-tables: {len(rows)} cells and {len(pairs)} pairs from {len(args.evals)} evaluations -> {args.out_md}")


def _ch7b_figures(args) -> None:
    from reap.ch7b.figures import make_drift_figure, make_goal_modes_figure

    make_goal_modes_figure(args.shard, args.out_goal_png, args.out_goal_pdf, alpha=args.alpha, cross=args.cross)
    make_drift_figure(args.traces, args.labels, args.out_drift_png, args.out_drift_pdf)
    say(
        f"ch7b-figures: Fig 7.5 from {args.shard}, tracker drift of {len(args.traces)} rollouts -> {args.out_drift_png}"
    )


def _ch7b_slot_figures(args) -> None:
    from reap.ch7b.figures import make_goal_slot_figure, make_goal_slot_sequence_figure

    kw = {"top_k": args.top_k, "cross": args.cross}
    fig = make_goal_slot_figure(args.traces, args.modes, args.out_fig_png, args.out_fig_pdf, **kw)
    make_goal_slot_sequence_figure(
        args.traces, args.modes, args.out_seq_png, args.out_seq_pdf, slot=args.slot, frames=args.frames, **kw
    )
    shares = "; ".join(
        f"{mode}: on the target {a['target']:.0%}, on another cap {a['other']:.0%}"
        for mode, a in fig["slot_attention"].items()
    )
    say(f"ch7b-slot-figures: Figs 7.10-7.11, slots' best patches ({shares}) -> {args.out_fig_png}")


def _ch7b_probe_repl(args) -> None:
    from reap.ch7b.probe import SceneConfig, write_probe

    r = write_probe(
        args.out,
        args.out_md,
        config_path=args.config,
        runs=args.runs,
        steps=args.steps,
        seed=args.seed,
        train_scenes=args.train_scenes,
        heldout_scenes=args.heldout_scenes,
        scene=SceneConfig(hint_radius=args.hint_radius),
    )
    last = {row["run"]: row for row in r["rows"]}  # each run's last checkpoint
    errors = "; ".join(f"{run} {row['error_px']:.2f} px" for run, row in last.items())
    say(
        f"ch7b-probe-repl: localisation error at {r['steps'][-1]} steps {errors} (hint alone "
        f"{r['baselines']['hint_px']:.2f} px), {r['timing']['cpu_seconds'] / 60:.1f} CPU-min -> {args.out}"
    )


# The scene and the tracker, as the config's ch7b blocks give them (data and evaluation alike).
SCENE_TRACKER = (
    arg("--scene", help="GoalSceneConfig's fields, as JSON"),
    arg("--tracker", help="TrackerConfig's fields, as JSON"),
)

COMMANDS = (
    command(
        "ch7b-data",
        "one shard of goal-conditioned expert demonstrations, target pixel tracked",
        _ch7b_data,
        arg("--demos", type=int),
        arg("--seed", type=int),
        arg("--offsets-per-demo", type=int, default=None, help="sub-sampled trajectories kept per demonstration"),
        SCENE_TRACKER,
        arg("--out"),
    ),
    command(
        "ch7b-train",
        "behavioural cloning of one Table 7.2/7.3 pipeline and goal mode, one seed",
        _ch7b_train,
        arg("--pipeline"),
        arg("--spec", help='{"model": {encoder, frames, goal, head}, "train": {...}}, as JSON'),
        arg("--shards", nargs="+"),
        arg("--seed", type=int),
        arg("--out-dir"),
    ),
    command(
        "ch7b-evaluate",
        "roll a trained pipeline out on the shared scenes, the tracker online",
        _ch7b_evaluate,
        arg("--model"),
        arg("--trials", type=int),
        arg("--episode-seed", type=int, help="scenes shared by every pipeline"),
        arg("--max-seconds", type=float),
        arg("--tracker-hz", type=int, help="camera frames per second the tracker sees"),
        arg("--num-inference-steps", type=int, default=None),
        arg(
            "--goal-pixel",
            choices=["tracked", "true"],
            default="tracked",
            help="the pixel the policy reads: the tracker's (the tables), or the target's true one (diagnosis)",
        ),
        SCENE_TRACKER,
        ROUND_ARGS,
        arg("--out", help="the round's record (eval.json of a single round)"),
        arg("--trace", default=None, help="trial 0's tracked and true pixels (.npz); only the round that holds it"),
    ),
    command(
        "ch7b-readout",
        "whether a trained pipeline's embedding determines the target pixel: held-out ridge R^2",
        _ch7b_readout,
        arg("--model"),
        arg("--shards", nargs="+", help="the shards the pipeline was trained on"),
        arg("--valid-fraction", type=float, help="the training's held-out share (ch7b.train.valid_fraction)"),
        arg("--out"),
    ),
    command(
        "ch7b-tables",
        "Tables 7.2 and 7.3 from the evaluations",
        _ch7b_tables,
        arg("--evals", nargs="+"),
        arg(
            "--readouts", nargs="*", default=[], help="each run's readout.json (reap ch7b-readout), beside its success"
        ),
        arg("--out-csv"),
        arg("--out-pairs-csv"),
        arg("--out-md"),
    ),
    command(
        "ch7b-figures",
        "Fig 7.5 (the goal modes on a frame) and the tracker-drift figure",
        _ch7b_figures,
        arg("--shard", help="a demonstration shard (its first frame is drawn)"),
        arg("--alpha", type=float),
        arg("--cross", type=int),
        arg("--traces", nargs="+", help="evaluation traces (trial 0) whose drift is plotted"),
        arg("--labels", nargs="+"),
        figure_files("goal"),
        figure_files("drift"),
    ),
    command(
        "ch7b-slot-figures",
        "Figs 7.10-7.11: a RepL pipeline's slots, pixel drawn vs coordinates",
        _ch7b_slot_figures,
        arg("--traces", nargs="+", help="evaluation traces (trial 0) with slot plans, one per mode"),
        arg("--modes", nargs="+", help="each trace's goal mode, in order"),
        arg("--slot", type=int, default=0, help="Fig 7.11's slot (0-based)"),
        arg("--frames", type=int, default=6, help="Fig 7.11's policy steps shown"),
        arg("--top-k", type=int, default=3),
        arg("--cross", type=int, default=3, help="arm of the cross drawn at the target pixel, px"),
        figure_files("fig"),
        figure_files("seq"),
    ),
    command(
        "ch7b-probe-repl",
        "can RepL localise a small target? supervised synthetic scenes, RepL's parts varied, ResNet18 beside",
        _ch7b_probe_repl,
        arg(
            "--config",
            default="config/config.yaml",
            help="profile whose ch7b ModifiedDP encoder and optimiser are used",
        ),
        arg("--runs", nargs="+", default=None, help="<variant>:<mode> pairs (default: reap.ch7b.probe.DEFAULT_RUNS)"),
        arg("--steps", type=int, nargs="+", default=[250, 500, 1000], help="optimiser-step checkpoints"),
        arg("--seed", type=int, default=0),
        arg("--train-scenes", type=int, default=4096),
        arg("--heldout-scenes", type=int, default=256),
        arg("--hint-radius", type=float, default=4.0, help="px: how far from the target's centre the hint may lie"),
        arg("--out", default="results/probes/repl_localisation.json"),
        arg("--out-md", default="results/probes/repl_localisation.md"),
    ),
)

"""`reap ch6-*`: chapter 6 (one-shot visual servoing on the simulated gantry, Table 6.2, Figs 6.8-6.10).

Every subcommand ends with one summary line on stderr, so a Snakemake log shows at a
glance what a job did.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from reap.core.cli import (
    FIGURE_FILES,
    ROUND_ARGS,
    TABLE_FILES,
    TUNED,
    arg,
    command,
    keywords,
    round_plan_arg,
    run_tune,
    say,
    tune_args,
    tuned_spec,
)


def _ch6_spiral(args) -> None:
    from reap.ch6.data import generate_spiral_shard
    from reap.ch6.spiral import SpiralConfig

    spiral_config = SpiralConfig(depth=args.depth_mm / 1e3)
    s = generate_spiral_shard(args.out, args.seed, args.indices, args.pairs, spiral_config=spiral_config)
    say(
        f"ch6-spiral: spirals {s['spirals']} of seed {args.seed}, {s['samples']} pairs, "
        f"{s['seconds_per_spiral']:.1f} s per spiral ({s['pairs_per_second']:.0f} pairs/s) -> {args.out}"
    )


def _ch6_expert_demo(args) -> None:
    from reap.ch6.data import save_expert_demo
    from reap.ch6.expert import record_expert_demo

    t0 = time.perf_counter()
    demo = record_expert_demo(args.seed, n_mushrooms=args.n_mushrooms)
    save_expert_demo(args.out, demo)
    seg = demo["segment"]
    say(
        f"ch6-expert-demo: seed {args.seed}, {demo['n_mushrooms']} mushrooms, {demo['servo_steps']} servo steps, "
        f"manipulation cut at step {seg.cut_index} ({len(seg.actions)} steps), "
        f"{'succeeded' if demo['success'] else 'FAILED'}, {time.perf_counter() - t0:.1f} s -> {args.out}"
    )


def _ch6_detection_data(args) -> None:
    from reap.ch6.data import write_detection_dataset

    t0 = time.perf_counter()
    s = write_detection_dataset(args.out, args.seed, args.images)
    say(
        f"ch6-detection-data: {s['n_images']} images, {s['n_boxes']} boxes (seed {args.seed}), "
        f"{time.perf_counter() - t0:.1f} s -> {args.out}"
    )


def _ch6_train(args) -> None:
    from reap.ch6.train import train_ch6_variant
    from reap.ch6.tune import apply_ch6_params

    m = train_ch6_variant(args.variant, tuned_spec(args, apply_ch6_params), args.data, args.seed, args.out_dir)
    say(
        f"ch6-train {args.variant} seed {args.seed}: val error {m['val_tp_error_mm']:.2f} mm (best "
        f"{m['best_val_tp_error_mm']:.2f}) after {len(m['epochs'])} epoch(s), {m['data']['n_train_windows']} "
        f"windows, {m['parameters']['total']:,} parameters, {m['timing']['total_seconds']:.1f} s -> {m['model_path']}"
    )


def _ch6_train_detector(args) -> None:
    from reap.ch6.train_detector import train_ch6_detector

    m = train_ch6_detector(json.loads(args.spec), args.data, args.seed, args.out_dir)
    v = m["val"]
    say(
        f"ch6-train-detector seed {args.seed}: held-out AP@0.5 {v['ap50']:.3f}, precision {v['precision']:.3f}, "
        f"recall {v['recall']:.3f} on {m['data']['n_val_images']} images, {m['parameters']['total']:,} parameters, "
        f"{m['timing']['total_seconds']:.1f} s -> {m['model_path']}"
    )


def _ch6_tune(args) -> None:
    from reap.ch6.tune import tune_ch6_variant

    run_tune(args, tune_ch6_variant, "ch6-tune", digits=3, data_paths=args.data)


def _ch6_evaluate(args) -> None:
    from reap.ch6.evaluate import evaluate_ch6

    r = evaluate_ch6(
        args.variant,
        args.model,
        args.demo,
        args.trials,
        args.eval_seed,
        args.seed,
        args.out,
        args.trace,
        args.offline,
        args.embeddings,
        args.visited,
        first_trial=args.first_scene,
        round_index=args.round,
        plan=round_plan_arg(args),
        **keywords(args, "max_servo_seconds", "threads"),
    )
    per = ", ".join(f"{k}: {v['successes']}/{v['trials']}" for k, v in r["per_cluster_size"].items() if v["trials"])
    causes = ", ".join(f"{k} {v}" for k, v in r["causes"].items())
    say(
        f"ch6-evaluate {args.variant} seed {args.seed}: success {r['success_rate']:.2f} over {r['trials']} trials "
        f"(per cluster size {per}; failures {causes}), batch-1 inference {r['inference_ms_batch1']:.1f} ms, "
        f"{r['wall_seconds']:.1f} s -> {args.out}"
    )


def _ch6_evaluate_baseline(args) -> None:
    from reap.ch6.evaluate import evaluate_ch6_baseline

    r = evaluate_ch6_baseline(
        args.baseline, args.demo, args.trials, args.eval_seed, args.out, max_servo_seconds=args.max_servo_seconds
    )
    say(f"ch6-evaluate-baseline {args.baseline}: success {r['success_rate']:.2f} over {r['trials']} trials "
        f"(failures {r['causes']}) -> {args.out}")  # fmt: skip


def _ch6_diagnose(args) -> None:
    from reap.ch6.diagnose import diagnose_model
    from reap.core.io import write_json_atomic

    record = diagnose_model(args.model, args.data, args.visited)
    write_json_atomic(args.out, record)
    loop = record.get("closed_loop", {}).get("below_grasp", {})
    say(
        f"ch6-diagnose {record['variant']} seed {record['seed']}: "
        f"{loop.get('steps_predicting_down', '-')} of {loop.get('steps', '-')} steps below the grasp point "
        f"said 'further down' -> {args.out}"
    )


def _ch6_diagnosis_figure(args) -> None:
    from reap.ch6.diagnose import make_diagnosis_figure

    records = [json.loads(Path(p).read_text()) for p in args.diagnoses]
    make_diagnosis_figure(records, args.out_png, args.out_pdf)
    say(f"ch6-diagnosis-figure: {len(records)} approaches -> {args.out_png}")


def _ch6_envelope(args) -> None:
    from reap.ch6.data import load_expert_demo
    from reap.ch6.envelope import envelope_record, grasp_envelope, make_envelope_figure
    from reap.core.io import write_json_atomic

    segment = load_expert_demo(args.demo)["segment"]
    record = envelope_record(grasp_envelope(segment, args.dxy_mm, args.dz_mm, args.trials, args.seed), args.threshold)
    write_json_atomic(args.out_json, record)
    make_envelope_figure(record, args.out_png, args.out_pdf)
    say(f"ch6-envelope: tolerances {json.dumps(record['tolerances'])} -> {args.out_png}")


def _ch6_table(args) -> None:
    from reap.ch6.analysis import make_table

    rows, _ = make_table(args.evals, args.out_csv, args.out_md, args.out_causes, envelope=args.envelope)
    shown = ", ".join(f"{r['approach']} {r['success_mean']:.2f}" for r in rows)
    causes = f"causes against {args.envelope}" if args.envelope else "causes against the provisional thresholds"
    say(f"ch6-table: {len(rows)} approaches from {len(args.evals)} eval files ({shown}; {causes}) -> {args.out_md}")


def _ch6_figures(args) -> None:
    from reap.ch6.figures import make_figures

    paths = make_figures(args.offline, args.agent_trace, args.embeddings, args.out_dir, agent=args.agent)
    say(f"ch6-figures: wrote {len(paths)} files -> {args.out_dir}")


LEARNED = ["vq-rec", "vq-norec", "cnn-c2f"]  # the approaches trained by ch6-train
DEMO = arg("--demo", help="expert demo (ch6-expert-demo): its manipulation is replayed")

COMMANDS = (
    command(
        "ch6-spiral",
        "conical-spiral training pairs (§6.3), one HDF5 shard",
        _ch6_spiral,
        arg("--seed", type=int),
        arg("--indices", type=int, nargs="+", help="spiral indices of this shard"),
        arg("--pairs", type=int, help="pairs per spiral (thesis: ~981)"),
        arg("--depth-mm", type=float, default=0.0, help="start this far below the grasp pose (thesis: 0)"),
        arg("--out"),
    ),
    command(
        "ch6-expert-demo",
        "the single expert demonstration (servo, grasp, twist, lift)",
        _ch6_expert_demo,
        arg("--seed", type=int),
        arg("--n-mushrooms", type=int, default=None, help="cluster size (default: drawn, 2-5)"),
        arg("--out"),
    ),
    command(
        "ch6-detection-data",
        "labelled images for yolo-vs's detector (thesis: 200)",
        _ch6_detection_data,
        arg("--seed", type=int),
        arg("--images", type=int),
        arg("--out"),
    ),
    command(
        "ch6-train",
        "train vq-rec, vq-norec or cnn-c2f (one seed) on spiral shards",
        _ch6_train,
        arg("--variant", choices=list(LEARNED)),
        arg("--spec", help='{"model": {...}, "loss": {...}, "train": {...}, "augment": {...}}'),
        arg("--data", nargs="+", help="spiral shards"),
        arg("--seed", type=int),
        arg("--out-dir"),
        TUNED,
    ),
    command(
        "ch6-train-detector",
        "train yolo-vs's detector on a detection set",
        _ch6_train_detector,
        arg("--spec", help='{"model": {"detector": {...}}, "train": {...}, "augment": {...}}'),
        arg("--data", help="detection set (ch6-detection-data)"),
        arg("--seed", type=int),
        arg("--out-dir"),
    ),
    command(
        "ch6-tune",
        "Optuna study of one learned variant (val_tp_error_mm); writes tuned.yaml",
        _ch6_tune,
        tune_args(
            variants=list(LEARNED),
            spec_help="the variant's spec, as JSON",
            space_help="search space, JSON (train.lr, loss.beta, loss.lambda_rec, ...)",
            tune_help="n_trials, seed, pruner, storage, results_dir, as JSON",
        ),
        arg("--data", nargs="+"),
    ),
    command(
        "ch6-evaluate",
        "servo + replay on the shared trials; Figs 6.8-6.10 inputs",
        _ch6_evaluate,
        arg("--variant", choices=["yolo-vs", "cnn-c2f", "vq-norec", "vq-rec"]),
        arg("--model", help="model.pt (ch6-train or ch6-train-detector)"),
        DEMO,
        arg("--trials", type=int, help="thesis: 50"),
        arg("--eval-seed", type=int, help="the same for every approach and seed"),
        arg("--seed", type=int, help="training seed of the model"),
        ROUND_ARGS,
        arg("--out", help="the round's record (eval.json of a single round)"),
        arg("--trace", default=None, help="trace.npz: rollout from the demo's start (Fig 6.9); round 0 only"),
        arg("--offline", default=None, help="offline.npz: predictions on the demo (Fig 6.8); round 0 only"),
        arg("--embeddings", default=None, help="embeddings.npz of the demo's frames (Fig 6.10); round 0 only"),
        arg("--visited", default=None, help="visited.npz: every servo step of the round (ch6-diagnose); round 0 only"),
        arg("--max-servo-seconds", type=float, default=30.0),
        arg("--threads", type=int, default=1, help="torch threads (latency is reported for this)"),
    ),
    command(
        "ch6-evaluate-baseline",
        "an image-free baseline of Table 6.2 on the shared trials",
        _ch6_evaluate_baseline,
        arg("--baseline", choices=["straight-down", "cluster-centre"]),
        DEMO,
        arg("--trials", type=int),
        arg("--eval-seed", type=int, help="the same as the approaches'"),
        arg("--out", help="eval.json"),
        arg("--max-servo-seconds", type=float, default=30.0),
    ),
    command(
        "ch6-diagnose",
        "a learned model's height error along the descent, offline and closed loop",
        _ch6_diagnose,
        arg("--model", help="model.pt (ch6-train), with its train_metrics.json beside it"),
        arg("--visited", help="visited.npz of its evaluation (ch6-evaluate --visited)"),
        arg("--data", nargs="+", help="the spiral shards it trained on"),
        arg("--out", help="diagnosis.json"),
    ),
    command(
        "ch6-diagnosis-figure",
        "Fig 6 diagnosis: the signed z error against the height above the grasp point",
        _ch6_diagnosis_figure,
        arg("--diagnoses", nargs="+", help="diagnosis.json of each approach"),
        FIGURE_FILES,
    ),
    command(
        "ch6-envelope",
        "the grasp envelope: replayed-grasp success vs the servo end point",
        _ch6_envelope,
        DEMO,
        arg("--dxy-mm", type=float, nargs="+", help="horizontal offsets (mm), 0 included"),
        arg("--dz-mm", type=float, nargs="+", help="height offsets (mm, + too high), 0 included"),
        arg("--trials", type=int, help="clusters per grid cell"),
        arg("--seed", type=int),
        arg("--threshold", type=float, default=0.5, help="success rate that counts as holding"),
        arg("--out-json"),
        FIGURE_FILES,
    ),
    command(
        "ch6-table",
        "Table 6.2 and the failure-cause table from eval.json files",
        _ch6_table,
        TABLE_FILES,
        arg("--out-causes", default=None, help="failure causes as CSV"),
        arg(
            "--envelope",
            default=None,
            help="the run's envelope.json (ch6-envelope): failure causes are read against its tolerances "
            "(without it: the fixed provisional thresholds)",
        ),
    ),
    command(
        "ch6-figures",
        "Figs 6.8, 6.9, 6.10 as fig_6_{8,9,10}.{png,pdf}",
        _ch6_figures,
        arg("--offline", nargs="+", help="offline.npz of each IL approach (Fig 6.8)"),
        arg("--agent-trace", help="trace.npz of the Fig 6.9 agent"),
        arg("--agent", default="vq-rec", help="label of that agent"),
        arg("--embeddings", nargs="+", help="embeddings.npz of each IL approach (Fig 6.10)"),
        arg("--out-dir"),
    ),
)

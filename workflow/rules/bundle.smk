# Deployment bundles: trained policies exported for a robot controller, verified before they leave.
# Code: src/reap/bundle.  `snakemake --cores all bundles`; `rule all` includes them when
# bundle.enabled is true.  Paths: rules/common.smk.


localrules:
    bundles,


# The network as ONNX and TorchScript, the recorded observations, the manifest and the
# model card; the folder is written whole or not at all.
rule bundle_export:
    input:
        unpack(bundle_robot_inputs),
        model=f"{RESULTS}/{{bchapter}}/{{bvariant}}/seed{{seed}}/model.pt",
        eval=f"{RESULTS}/{{bchapter}}/{{bvariant}}/seed{{seed}}/eval.json",
    output:
        manifest=f"{BUNDLES}/{{bchapter}}/{{bvariant}}/seed{{seed}}/manifest.json",
    log:
        f"{LOGS}/bundle_export/{{bchapter}}-{{bvariant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/bundle_export/{{bchapter}}-{{bvariant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=3000,
    params:
        out_dir=lambda wc, output: os.path.dirname(output.manifest),
        episodes=BUNDLE["parity_episodes"],
        seconds=BUNDLE["parity_seconds"],
    shell:
        "reap bundle-export --model {input.model} --eval {input.eval} --out-dir {params.out_dir}"
        " --policy-id {wildcards.bchapter}/{wildcards.bvariant}/seed{wildcards.seed}"
        " --parity-episodes {params.episodes} --parity-seconds {params.seconds} > {log} 2>&1"


# Parity (ONNX and TorchScript against the eager policy), the bundle driven through its
# runner on the policy's own evaluation trials, and batch-1 latency.
rule bundle_verify:
    input:
        unpack(bundle_robot_inputs),
        manifest=f"{BUNDLES}/{{bchapter}}/{{bvariant}}/seed{{seed}}/manifest.json",
        model=f"{RESULTS}/{{bchapter}}/{{bvariant}}/seed{{seed}}/model.pt",
        eval=f"{RESULTS}/{{bchapter}}/{{bvariant}}/seed{{seed}}/eval.json",
    output:
        f"{BUNDLES}/{{bchapter}}/{{bvariant}}/seed{{seed}}.verification.json",
    log:
        f"{LOGS}/bundle_verify/{{bchapter}}-{{bvariant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/bundle_verify/{{bchapter}}-{{bvariant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=3000,
    params:
        bundle=lambda wc, input: os.path.dirname(input.manifest),
        trials=(f"--trials {BUNDLE['closed_loop_trials']}" if BUNDLE["closed_loop_trials"] else ""),
    shell:
        "reap bundle-verify --bundle {params.bundle} --model {input.model} --eval {input.eval}"
        " {params.trials} --out {output} > {log} 2>&1"


rule bundles:
    input:
        BUNDLE_VERIFICATIONS,

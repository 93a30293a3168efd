"""reap.core.provenance: every result names the code, config and data that made it, and the
report flags results made by other code, and checkpoints that are gone."""

import json
import shutil
from pathlib import Path

import pytest

from reap.core import provenance
from reap.core.provenance import check_table, code_parts, file_sha256, run_provenance, table_provenance
from reap.core.report import build_report
from reap.core.tracking import tracked_run


@pytest.fixture
def uri(tmp_path, monkeypatch):
    u = f"sqlite:///{tmp_path / 'db' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", u)
    return u


@pytest.fixture
def package_copy(tmp_path, monkeypatch):
    """A copy of the reap package that the code hash reads instead of the real one."""
    root = tmp_path / "reap"
    shutil.copytree(provenance.PACKAGE_ROOT, root, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(provenance, "PACKAGE_ROOT", root)
    provenance.code_part_hash.cache_clear()
    yield root
    provenance.code_part_hash.cache_clear()


def test_code_hash_follows_the_chapter_and_shared_code_only(package_copy):
    before = code_parts("ch4")
    assert set(before) == {"core", "sims", "chapters.py", "cli.py", "__init__.py", "ch4"}
    (package_copy / "ch4" / "expert.py").write_text("# edited\n", encoding="utf-8")
    provenance.code_part_hash.cache_clear()
    after = code_parts("ch4")
    assert after["ch4"] != before["ch4"]
    assert {k: v for k, v in after.items() if k != "ch4"} == {k: v for k, v in before.items() if k != "ch4"}
    assert provenance.code_hash("ch4") != provenance.code_hash("ch5")
    (package_copy / "ch5" / "expert.py").write_text("# another chapter's edit\n", encoding="utf-8")
    provenance.code_part_hash.cache_clear()
    assert code_parts("ch4") == after  # chapter 5's code is not chapter 4's


def test_run_records_inputs_and_logs_them_as_mlflow_datasets(uri, tmp_path):
    shard = tmp_path / "shard0.hdf5"
    shard.write_bytes(b"demonstrations")
    params = {"train": {"lr": 0.001}}
    with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params=params, inputs={"train": [shard]}) as run:
        prov = run.provenance
    assert prov["mlflow_run_id"] == run.run_id
    assert prov["inputs"] == {"train": {str(shard): file_sha256(shard)}}
    assert prov["config_hash"] == provenance.config_hash(params)
    assert prov["code_hash"] == provenance.code_hash("ch4") and prov["git_commit"]
    from mlflow.tracking import MlflowClient

    got = MlflowClient(tracking_uri=uri).get_run(run.run_id)
    inputs = got.inputs.dataset_inputs
    assert [d.dataset.name for d in inputs] == ["shard0.hdf5"]
    assert inputs[0].dataset.digest == file_sha256(shard)[:32]
    assert {t.key: t.value for t in inputs[0].tags}["mlflow.data.context"] == "train"
    assert got.data.tags["code_hash"] == prov["code_hash"]


def _eval_record(tmp_path, name, variant, seed, train_parts, eval_parts, model=True):
    model_path = tmp_path / f"{name}.pt"
    if model:
        model_path.write_bytes(b"w")
    prov = {
        "git_commit": "abc",
        "git_dirty": False,
        "code_hash": "h",
        "config_hash": "c",
        "mlflow_run_id": f"run-{name}",
    }
    eval_prov = {**prov, "code_parts": eval_parts, "inputs": {"model": {str(model_path): "sha"}} if model else {}}
    return {
        "variant": variant,
        "seed": seed,
        "_path": str(tmp_path / f"{name}.json"),
        "provenance": eval_prov,
        "train_provenance": {**prov, "code_parts": train_parts, "inputs": {}} if model else None,
    }


def test_check_table_flags_other_code_and_missing_checkpoints(tmp_path):
    now = code_parts("ch4")
    old = {**now, "ch4": "0000000000000000"}
    records = [
        _eval_record(tmp_path, "fresh", "A", 0, now, now),
        _eval_record(tmp_path, "old_train", "A", 1, old, now),
        _eval_record(tmp_path, "old_eval", "B", 0, now, old),
        _eval_record(tmp_path, "expert", "Expert", 0, None, now, model=False),
    ]
    prov = table_provenance("table_4_2", "ch4", records)
    assert set(prov["rows"]) == {"A", "B", "Expert"} and prov["one_commit_and_code"]
    check = check_table(prov)
    assert [(s["row"], s["seed"]) for s in check["stale"]] == [("A", 1), ("B", 0)]
    assert check["differing_parts"] == ["ch4"]
    # a stale training reruns from its model, a stale evaluation from its eval.json; nothing else
    assert (
        check["rerun"] == f"snakemake --cores all --forcerun {tmp_path / 'old_eval.json'} {tmp_path / 'old_train.pt'}"
    )
    assert check["missing_checkpoints"] == [] and check["restore"] is None

    (tmp_path / "fresh.pt").unlink()
    check = check_table(prov)
    assert check["missing_checkpoints"] == [str(tmp_path / "fresh.pt")]
    assert check["restore"] == f"snakemake --cores all --forcerun {tmp_path / 'fresh.pt'}"


def test_a_result_without_provenance_counts_as_stale(tmp_path):
    record = {"variant": "A", "seed": 0, "_path": str(tmp_path / "eval.json")}
    check = check_table(table_provenance("table_4_2", "ch4", [record]))
    assert len(check["stale"]) == 1 and check["differing_parts"] == ["unknown"]


def test_report_states_each_tables_provenance_and_warns_when_stale(tmp_path):
    now = code_parts("ch4")
    fresh = table_provenance("table_4_2", "ch4", [_eval_record(tmp_path, "a", "A", 0, now, now)])
    path = tmp_path / "results" / "ch4" / "table_4_2.provenance.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(fresh), encoding="utf-8")
    text = build_report([path], tmp_path / "results" / "report.md")
    assert "## Where the numbers came from" in text and "one commit and one code hash" in text
    assert "Every result was made by the code of the current tree." in text and "Warning" not in text

    stale = table_provenance("table_4_2", "ch4", [_eval_record(tmp_path, "b", "A", 0, {**now, "core": "x"}, now)])
    path.write_text(json.dumps(stale), encoding="utf-8")
    text = build_report([path], tmp_path / "results" / "report.md")
    assert "**Stale:** 1 of them" in text and "`core`" in text
    assert f"--forcerun {tmp_path / 'b.pt'}" in text and "> **Warning:** 1 results" in text


def test_run_provenance_hashes_every_input(tmp_path):
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(b"1")
    b.write_bytes(b"2")
    prov = run_provenance("ch5", {"x": 1}, {"train": [a, b], "unused": []})
    assert set(prov["inputs"]) == {"train"} and prov["inputs"]["train"][str(a)] != prov["inputs"]["train"][str(b)]
    assert Path(str(a)).exists() and prov["mlflow_run_id"] is None

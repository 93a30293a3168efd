#!/usr/bin/env bash
# Rerun one chapter's smoke targets from nothing: every rule of that chapter is forced, the
# other chapters are not built.  What a CI job runs for a change that touches one chapter
# (.ci/changed_chapters.py names them).
#   bash .ci/rerun_chapter.sh ch6 [--cores N]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
chapter="${1:?chapter: ch4, ch5, ch6, ch7a or ch7b}"
shift
case "$chapter" in
    ch4) targets="results/ch4/table_4_2.md results/ch4/fig_4_5.png" ;;
    ch5) targets="results/ch5/table_5_1.md results/ch5/fig_5_7.png" ;;
    ch6) targets="results/ch6/table_6_2.md results/ch6/fig_6_8.png results/ch6/fig_6_envelope.png" ;;
    ch7a | ch7b) targets="$chapter" ;;
    *) echo "rerun_chapter: unknown chapter $chapter" >&2; exit 2 ;;
esac
# shellcheck disable=SC2207
rules=($(snakemake --configfile config/smoke.yaml --list-rules 2>/dev/null | grep -E "^${chapter}(_|$)" | grep -vx "$chapter"))
echo "== $chapter: forcing ${#rules[@]} rules -> $targets"
snakemake --cores "${CORES:-2}" --configfile config/smoke.yaml "$@" --forcerun "${rules[@]}" -- $targets

# The test suite (.ci/run, as README.md gives it), and the smoke targets of every chapter a
# change touches, rerun from nothing (.ci/changed_chapters.py, .ci/rerun_chapter.sh).
name: ci

on:
  push:
    branches: [main]
  pull_request:

concurrency:
  group: ${{ github.workflow }}-${{ github.ref }}
  cancel-in-progress: true

env:
  PYTHON_VERSION: "3.11"
  MUJOCO_GL: egl

jobs:
  tests:
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON_VERSION }}
          cache: pip
          cache-dependency-path: environment.lock
      - name: System libraries (EGL and OpenGL for MuJoCo and OpenCV)
        run: sudo apt-get update && sudo apt-get install -y --no-install-recommends libegl1 libgl1 libglib2.0-0
      - name: .ci/run
        run: CI=true bash .ci/run

  changed:
    runs-on: ubuntu-24.04
    outputs:
      chapters: ${{ steps.diff.outputs.chapters }}
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON_VERSION }}
      - id: diff
        name: Chapters the change touches
        run: |
          pip install --quiet pyyaml
          base="${{ github.event.pull_request.base.sha || github.event.before }}"
          if ! git cat-file -e "$base^{commit}" 2>/dev/null; then base="$(git rev-list --max-parents=0 HEAD)"; fi
          chapters="$(python .ci/changed_chapters.py "$base" HEAD | python -c 'import json,sys; print(json.dumps(sys.stdin.read().split()))')"
          echo "chapters=$chapters" >> "$GITHUB_OUTPUT"
          echo "chapters to rerun: $chapters"

  chapter:
    needs: changed
    if: needs.changed.outputs.chapters != '[]'
    runs-on: ubuntu-24.04
    timeout-minutes: 120
    strategy:
      fail-fast: false
      matrix:
        chapter: ${{ fromJSON(needs.changed.outputs.chapters) }}
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON_VERSION }}
          cache: pip
          cache-dependency-path: environment.lock
      - name: System libraries
        run: sudo apt-get update && sudo apt-get install -y --no-install-recommends libegl1 libgl1 libglib2.0-0
      - name: Install (README.md's two commands, the part before snakemake)
        run: |
          python -m venv .venv
          .venv/bin/pip install --no-deps -r environment.lock
          .venv/bin/pip install --no-deps --no-build-isolation -e .
      # The other chapters' smoke results, from the last run that built them: their jobs stay
      # up to date, so only this chapter's rules run (and the report, if asked for).
      - uses: actions/cache@v4
        with:
          path: |
            results
            data/robomimic
          key: smoke-results-${{ matrix.chapter }}-${{ github.sha }}
          restore-keys: |
            smoke-results-${{ matrix.chapter }}-
            smoke-results-
      - name: Rerun ${{ matrix.chapter }}'s smoke targets
        run: |
          . .venv/bin/activate
          bash .ci/rerun_chapter.sh "${{ matrix.chapter }}"
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: ${{ matrix.chapter }}-smoke
          path: |
            results/${{ matrix.chapter }}/*.md
            results/${{ matrix.chapter }}/*.csv
            results/${{ matrix.chapter }}/*.png
            results/logs/
          if-no-files-found: warn

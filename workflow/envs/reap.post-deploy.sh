#!/usr/bin/env bash
# Runs once inside the new conda env, from the workflow's working directory (the repo root).
set -euo pipefail
python -m pip install --no-deps -r environment.lock
python -m pip install --no-deps --no-build-isolation -e .

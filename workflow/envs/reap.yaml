# Conda environment of every rule, used only with `snakemake --sdm conda`.
# Conda provides the interpreter; the packages come from environment.lock through the
# post-deploy script beside this file (pip --no-deps, so the result is exactly the lock).
# Snakemake keys environments on this file's content: bump the line below whenever
# environment.lock changes, so the environment is rebuilt.
#   lock revision: 2
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip

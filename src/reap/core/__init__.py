"""What every chapter uses: configuration and its validation, atomic I/O, seeding, MLflow
tracking, the robomimic-layout HDF5 files, the Optuna framework, statistics and tables,
figures, the report, the benchmark harness and the network parts chapters share.

Nothing here imports a chapter; ``reap.chapters`` is where the chapters are gathered.
"""

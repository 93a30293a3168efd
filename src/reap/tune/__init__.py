"""Optuna hyperparameter search as a stage of the DAG (one study per chapter and variant)."""

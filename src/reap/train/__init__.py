"""Training procedures, one module per chapter."""

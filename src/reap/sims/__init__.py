"""Simulated scenes more than one chapter uses: the mushroom's spring root, the casing
soil, pose helpers, and the xArm6 scene with its mock-ups (chapters 5 and 7)."""

"""The simulated xArm6 with its eye-in-hand camera and the five mushroom mock-ups."""

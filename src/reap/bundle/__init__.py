"""Deployment bundles: trained policies exported for a robot controller (``results/bundles/``).

- ``export``: the network traced to ONNX and TorchScript with its pre- and post-processing
  inside, the recorded observations for a parity check, the manifest and the model card.
- ``adapters``: what differs by chapter (how a policy loads, its graph, its observation and
  action specs, its simulated robot); chapters 4 and 5 so far.
- ``runner``: the robot-side loader, step function and ``drive`` loop (numpy and onnxruntime
  only; copied into every bundle, ``reap-policy BUNDLE``); ``xarm_driver``: the xArm6 behind
  the runner's ``Robot`` interface; ``sim_robot``: the simulated robots behind the same one.
- ``verify``: parity, closed loop and latency, before a bundle leaves.
"""

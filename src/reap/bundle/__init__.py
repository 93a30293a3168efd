"""Deployment bundles: trained policies exported for a robot controller (``results/bundles/``).

- ``export``: the network traced to ONNX and TorchScript with its pre- and post-processing
  inside, the recorded observations for a parity check, the manifest and the model card.
- ``runner``: the robot-side loader and step function (numpy and onnxruntime only; copied
  into every bundle, ``reap-policy BUNDLE``).
"""

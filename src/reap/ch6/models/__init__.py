"""Chapter-6 models (Table 6.2): vq-rec, vq-norec, cnn-c2f and yolo-vs's detector.

``build_model(variant_spec(name, overrides))`` builds any of them; the servo models train
with ``loss(batch)`` and predict with ``predict(images, z)``, the detector trains with
``loss(images, boxes)`` and detects with ``detect(images)``.
"""

from reap.ch6.architecture import LEARNED_VARIANTS, THESIS_ORDER, VARIANTS, resolve_spec, variant_spec
from reap.ch6.models.builder import CHECKPOINT_FORMAT, build_model, load_checkpoint, load_model, save_checkpoint
from reap.ch6.models.detector import GridDetector, average_precision
from reap.ch6.models.servo import C2FServoNet, ServoModel, VQServoNet, count_parameters, frames_tensor

__all__ = [
    "CHECKPOINT_FORMAT",
    "LEARNED_VARIANTS",
    "THESIS_ORDER",
    "VARIANTS",
    "C2FServoNet",
    "GridDetector",
    "ServoModel",
    "VQServoNet",
    "average_precision",
    "build_model",
    "count_parameters",
    "frames_tensor",
    "load_checkpoint",
    "load_model",
    "resolve_spec",
    "save_checkpoint",
    "variant_spec",
]

"""Chapter 6's speed figures: parameter count and batch-1 latency of the servoing models."""

from __future__ import annotations


def model_figures(seconds: float, threads: int, repeats: int = 10) -> dict:
    """Parameter count and batch-1 latency (one prediction from a 5-frame history) of the
    chapter-6 models at the thesis's sizes (Table 6.1), and of yolo-vs's detector + controller."""
    from reap.ch6.evaluate import latency_ms
    from reap.ch6.models import VARIANTS, build_model, count_parameters, variant_spec
    from reap.ch6.predictors import make_predictor

    figures = {}
    for name in VARIANTS:
        model = build_model(variant_spec(name)).eval()
        figures[f"ch6_{name}_parameters"] = count_parameters(model)["total"]
        figures[f"ch6_{name}_inference_ms_batch1"] = latency_ms(make_predictor(model), repeats=repeats, warmup=2)
    return figures


def training_case(config):
    """The device check's case (reap.core.device_check): vq-rec (else the profile's first
    learned approach) as ch6-train builds it, on a batch of frame histories of the profile's size."""
    import torch

    from reap.ch6.config import ch6_approach_spec
    from reap.ch6.models import LEARNED_VARIANTS, build_model
    from reap.ch6.spec import resolve_train_spec
    from reap.core.device_check import TrainingCase, pick

    approach = pick([a for a in config["ch6"]["approaches"] if a in LEARNED_VARIANTS], "vq-rec")
    resolved = resolve_train_spec(approach, ch6_approach_spec(config, approach), 0)
    t = resolved["train"]
    batch_size = int(t["batch_size"])

    def build():
        model = build_model(resolved["model"])
        c, h, w = model.spec["image_shape"]
        g = torch.Generator().manual_seed(0)
        batch = {
            "images": torch.rand(batch_size, model.history, c, h, w, generator=g),
            "z": torch.rand(batch_size, model.history, generator=g) * 0.1,
            "targets": (torch.rand(batch_size, 3, generator=g) - 0.5) * 0.02,
        }
        return model, batch, lambda m, b: m.loss(b)[0]

    return TrainingCase(f"ch6 {approach}", build, batch_size, optimiser="adam", lr=float(t["lr"]))


CASES = (model_figures,)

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


CASES = (model_figures,)

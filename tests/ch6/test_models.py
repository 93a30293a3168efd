"""Chapter-6 models: shapes, the 14x21 grid, straight-through VQ, EMA, the loss terms, the detector."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reap.ch6.models import average_precision, build_model, count_parameters, load_model, save_checkpoint, variant_spec
from reap.ch6.predictors import box_to_target, central_box, focal_length_px

pytestmark = [pytest.mark.usefixtures("one_torch_thread"), pytest.mark.numerics]
SMALL = {"decoder": {"hidden": [16]}, "vq": {"codebook_size": 32}}


def _batch(b=3, t=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "images": torch.rand(b, t, 3, 56, 84, generator=g),
        "z": torch.rand(b, t, generator=g) * 0.1,
        "targets": (torch.rand(b, 3, generator=g) - 0.5) * 0.05,
    }


def test_thesis_sizes_give_the_14x21_grid_and_report_their_size():
    model = build_model(variant_spec("vq-rec"))
    assert model.grid == (14, 21)
    assert model.embedding_dim == 14 * 21 * 10
    assert tuple(model.quantiser.codebook.shape) == (1024, 10)
    assert [lstm.hidden_size for lstm in model.decoder.lstms] == [1024, 1024]
    with torch.no_grad():
        recon = model.image_decoder(torch.zeros(2, 10, 14, 21))
    assert recon.shape == (2, 3, 56, 84) and float(recon.min()) >= 0 and float(recon.max()) <= 1
    n = count_parameters(model)
    # Two 1,024-wide LSTMs over a 2,941-D input: far beyond the thesis's "< 800 k" parameters.
    assert n["total"] > 20_000_000 and n["codebook"] == 10240


@pytest.mark.parametrize("variant", ["vq-rec", "vq-norec", "cnn-c2f"])
def test_prediction_shapes_and_units(variant):
    model = build_model(variant_spec(variant, SMALL if variant != "cnn-c2f" else {}))
    model.eval()
    images = np.random.default_rng(0).integers(0, 256, (5, 56, 84, 3), dtype=np.uint8)
    pred = model.predict(images, np.full(5, 0.08, np.float32))
    assert pred.shape == (3,) and np.all(np.isfinite(pred))
    emb = model.embed(images)
    assert emb.shape == (5, model.embedding_dim)


def test_reconstruction_only_in_vq_rec():
    rec, norec = (build_model(variant_spec(v, SMALL)) for v in ("vq-rec", "vq-norec"))
    assert rec.image_decoder is not None and norec.image_decoder is None
    assert "ir" in rec.loss(_batch())[1] and "ir" not in norec.loss(_batch())[1]
    with pytest.raises(ValueError, match="lambda_rec"):
        variant_spec("vq-norec", {"lambda_rec": 0.5})


def test_loss_is_tp_plus_weighted_vq_plus_weighted_reconstruction():
    spec = variant_spec("vq-rec", {**SMALL, "lambda_rec": 0.7, "vq": {"codebook_size": 32, "beta": 0.3}})
    model = build_model(spec).eval()  # eval: the codebook does not move between the two calls
    model.quantiser.initialised.fill_(True)
    batch = _batch()
    total, parts = model.loss(batch)
    assert parts["vq"] == pytest.approx(0.3 * parts["vq_commit"], rel=1e-5)
    assert float(total.detach()) == pytest.approx(parts["tp"] + parts["vq"] + 0.7 * parts["ir"], rel=1e-5)


def test_straight_through_gradients_reach_the_encoder_and_ema_moves_the_codebook():
    model = build_model(variant_spec("vq-norec", SMALL)).train()
    model.loss(_batch())  # the first training batch initialises the codebook from the data
    before = model.quantiser.codebook.clone()
    # Only the target-position output: its gradient reaches the encoder only through the straight-through copy.
    model.zero_grad()
    pred = model.forward_batch(_batch(seed=1)["images"], _batch(seed=1)["z"])["pred"]
    pred.sum().backward()
    grad = model.encoder.net[0].weight.grad
    assert grad is not None and float(grad.abs().sum()) > 0
    assert not torch.equal(before, model.quantiser.codebook)  # EMA update in training mode
    assert all(p is not model.quantiser.codebook for p in model.parameters())  # a buffer, not a parameter
    frozen = model.quantiser.codebook.clone()
    model.eval()
    model.loss(_batch())
    assert torch.equal(frozen, model.quantiser.codebook)


def test_cnn_c2f_reads_only_the_last_frame():
    model = build_model(variant_spec("cnn-c2f")).eval()
    b = _batch()
    other = dict(b, images=b["images"].clone())
    other["images"][:, :-1] = 0.0
    assert torch.allclose(model.predict_batch(b["images"], b["z"]), model.predict_batch(other["images"], other["z"]))


def test_checkpoint_round_trip(tmp_path):
    model = build_model(variant_spec("vq-rec", SMALL)).eval()
    save_checkpoint(tmp_path / "m.pt", model)
    back = load_model(tmp_path / "m.pt")
    b = _batch()
    assert torch.equal(model.predict_batch(b["images"], b["z"]), back.predict_batch(b["images"], b["z"]))
    assert back.spec == model.spec


def test_detector_decode_and_nms_on_a_synthetic_target():
    det = build_model(variant_spec("yolo-vs")).eval()
    gh, gw = det.grid_shape()
    assert (gh, gw) == (14, 21)
    raw = torch.full((1, 5, gh, gw), -10.0)
    raw[0, 1:] = 0.0
    # A box 24x16 px centred at (42, 30): cell (7, 10); a weaker duplicate in the neighbouring cell.
    for (gy, gx), logit in (((7, 10), 4.0), ((7, 11), 2.0)):
        raw[0, 0, gy, gx] = logit
        raw[0, 1, gy, gx] = torch.logit(torch.tensor(42 / 4 - gx)) if gx == 10 else 0.0
        raw[0, 2, gy, gx] = torch.logit(torch.tensor(30 / 4 - gy))
        raw[0, 3, gy, gx] = float(np.log(24 / det.anchor))
        raw[0, 4, gy, gx] = float(np.log(16 / det.anchor))
    boxes, scores = det.decode(raw)[0]
    assert len(boxes) == 1, "NMS keeps one of two overlapping boxes"
    np.testing.assert_allclose(boxes[0], [30, 22, 54, 38], atol=1e-3)
    assert scores[0] == pytest.approx(torch.sigmoid(torch.tensor(4.0)).item())


def test_detector_targets_and_loss_gradient():
    det = build_model(variant_spec("yolo-vs")).train()
    obj, tgt, mask = det.targets([np.array([[30, 22, 54, 38]], np.float32), np.zeros((0, 4))])
    assert int(mask.sum()) == 1 and bool(mask[0, 7, 10])
    np.testing.assert_allclose(tgt[0, :2, 7, 10].numpy(), [0.5, 0.5], atol=1e-6)
    loss, parts = det.loss(torch.rand(2, 3, 56, 84), [np.array([[30, 22, 54, 38]], np.float32), np.zeros((0, 4))])
    loss.backward()
    assert parts["box"] > 0 and det.head.weight.grad is not None


def test_average_precision():
    gt = [np.array([[0, 0, 10, 10], [20, 20, 30, 30]], np.float32)]
    perfect = [(gt[0].copy(), np.array([0.9, 0.8]))]
    assert average_precision(perfect, gt)["ap"] == pytest.approx(1.0)
    half = [(np.array([[0, 0, 10, 10], [50, 50, 60, 60]], np.float32), np.array([0.9, 0.8]))]
    r = average_precision(half, gt)
    assert r["ap"] == pytest.approx(0.5) and r["precision"] == pytest.approx(0.5) and r["recall"] == pytest.approx(0.5)


def test_yolo_vs_geometry_has_no_notion_of_scale():
    f = focal_length_px()
    centre = central_box(np.array([[0, 0, 10, 10], [30, 20, 55, 36], [70, 40, 84, 56]]))
    np.testing.assert_array_equal(centre, [30, 20, 55, 36])
    # A box of the nominal cap's apparent size at the grasp pose, centred: nothing to do.
    from reap.ch6 import gripper as gg

    d_grasp = gg.PALM_ABOVE_TCP - 0.002
    w = f * 0.040 / d_grasp
    u, v = 42.5, 27.5
    g = box_to_target([u - w / 2, v - w / 2, u + w / 2, v + w / 2], f)
    np.testing.assert_allclose(g, 0.0, atol=1e-9)
    # A bigger cap at the same height looks nearer: the controller wants to go up (stops too high).
    g_big = box_to_target([u - 0.6 * w, v - 0.6 * w, u + 0.6 * w, v + 0.6 * w], f)
    assert g_big[2] > 0.005
    # A box below the image centre lies towards gripper -x; right of it towards -y.
    assert box_to_target([u - w / 2, v, u + w / 2, v + w], f)[0] < 0
    assert box_to_target([u, v - w / 2, u + w, v + w / 2], f)[1] < 0


def test_chunked_quantiser_matches_chapter_5s(monkeypatch):
    from reap.ch6.models import vq
    from reap.core.nn.vq import VectorQuantizerEMA

    monkeypatch.setattr(vq, "CHUNK", 100)  # several chunks even for a small input
    dense, chunked = VectorQuantizerEMA(10, 64, 10, seed=1), vq.ChunkedVectorQuantizerEMA(10, 64, 10, seed=1)
    x = torch.randn(4, 10, 14, 21, generator=torch.Generator().manual_seed(0))
    for _ in range(3):
        za, la, _ = dense(x)
        zb, lb, _ = chunked(x)
        assert torch.allclose(za, zb, atol=1e-5) and float(la) == pytest.approx(float(lb), rel=1e-5)
    assert torch.allclose(dense.codebook, chunked.codebook, atol=1e-5)


def test_the_z_reading_is_standardised_before_the_networks_read_it():
    from reap.ch6.architecture import Z_OFFSET, Z_SCALE, variant_spec
    from reap.ch6.models import build_model

    for variant in ("vq-norec", "cnn-c2f"):
        model = build_model(variant_spec(variant, {}))
        z = torch.tensor([Z_OFFSET, Z_OFFSET + Z_SCALE])
        assert model.z_input(z).tolist() == pytest.approx([0.0, 1.0])
    # A checkpoint written before the offset existed keeps reading z / z_scale.
    from reap.ch6.models.builder import model_from_checkpoint

    model = build_model(variant_spec("cnn-c2f", {"z_scale": 0.1}))
    old = {k: v for k, v in model.spec.items() if k != "z_offset"}
    loaded = model_from_checkpoint({"spec": old, "state_dict": model.state_dict()})
    assert (loaded.z_offset, loaded.z_scale) == (0.0, 0.1)

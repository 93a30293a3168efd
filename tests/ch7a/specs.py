"""Small chapter-7a pipelines for the tests: a BeT behind ResNet18 and a Diffusion Policy behind RepL."""

SIZE = 28  # camera side of the test observation file (4 x 4 RepL patches)
TRAIN = {
    "epochs": 1,
    "batch_size": 16,
    "lr": 1e-3,
    "weight_decay": 1e-6,
    "grad_clip": 1.0,
    "threads": 1,
    "val_action_windows": 8,
}
PIPELINES = {
    "BeT": {
        "encoder": {"type": "resnet18", "norm": "batch"},
        "head": {"type": "bet", "n_bins": 4, "window": 2, "n_layer": 1, "n_head": 2, "n_embd": 16, "dropout": 0.0},
    },
    "ModifiedDP": {
        "encoder": {"type": "repl", "layers": 1, "slots": 4},
        "head": {
            "type": "diffusion",
            "obs_horizon": 2,
            "pred_horizon": 4,
            "action_steps": 2,
            "num_train_timesteps": 10,
            "obs_feature_dim": 16,
            "down_dims": [16, 32],
            "step_embed_dim": 16,
            "n_groups": 4,
        },
    },
}

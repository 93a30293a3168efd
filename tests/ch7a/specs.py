"""Small chapter-7a pipelines for the tests (a BeT behind ResNet18 and a Diffusion Policy behind
RepL), and a minimal raw dataset file."""

import h5py
import numpy as np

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


def raw_file(path):
    """A minimal file in robomimic's raw layout, as robomimic serves it (no data_source attribute)."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = '{"env_name": "Lift", "type": 1, "env_kwargs": {}}'
        g = data.create_group("demo_0")
        g.create_dataset("states", data=np.zeros((3, 32)))
        g.create_dataset("actions", data=np.zeros((3, 7)))
        g.attrs["model_file"] = "<mujoco/>"
    return path

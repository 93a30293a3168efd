"""The recipes of chapter 5's low-dimensional head probe (reap.ch5.probe), without torch, so
the CLI can offer them when it builds its parser."""

from __future__ import annotations

#: recipe name -> (table label, head type, DP prediction_type)
RECIPES: dict[str, tuple[str, str, str | None]] = {
    "dense": ("Dense", "dense", None),
    "dp-epsilon": ("DP, epsilon prediction", "diffusion", "epsilon"),
    "dp-sample": ("DP, sample (x0) prediction", "diffusion", "sample"),
    "dp-v_prediction": ("DP, v prediction", "diffusion", "v_prediction"),
    "bet": ("BeT, Table 5.1's head", "bet", None),
    "bet-ce": ("BeT, cross-entropy (focal gamma 0)", "bet", None),
    "bet-bins8": ("BeT, 8 bins", "bet", None),
    "bet-offset10": ("BeT, offset loss x10", "bet", None),
    "bet-window1": ("BeT, one frame of history", "bet", None),
}
#: BeT recipes: what each changes in Table 5.1's BeT head (reap.ch5.architecture.HEAD_DEFAULTS),
#: among the choices the BeT paper and its code (notmahi/bet) leave open
BET_SETTINGS: dict[str, dict] = {
    "bet": {},
    "bet-ce": {"focal_gamma": 0.0},
    "bet-bins8": {"n_bins": 8},
    "bet-offset10": {"offset_loss_scale": 10.0},
    "bet-window1": {"window": 1},
}
#: what `reap ch5-probe-diffusion` and `reap ch5-probe-bet` run unless told: their head's
#: recipes, each beside Dense
DIFFUSION_RECIPES = tuple(name for name, (_, kind, _) in RECIPES.items() if kind in ("dense", "diffusion"))
BET_RECIPES = ("dense", *(name for name, (_, kind, _) in RECIPES.items() if kind == "bet"))

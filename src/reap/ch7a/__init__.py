"""Chapter 7a: the interpretable RepL module on robomimic Lift, Can and Square (Table 7.1).

What exists so far is the data stage and training, the parts every later step stands on:

* ``tasks`` -- the three tasks, their robosuite environments and robomimic registry keys;
* ``env`` -- robosuite environments made from robomimic's ``env_args``, seeded resets,
  replay of recorded states, CPU-friendly rendering;
* ``download`` -- robomimic's proficient-human raw datasets from its own registry, cached
  and checked (the online source);
* ``experts`` and ``generate`` -- scripted OSC waypoint experts and the raw robomimic files
  recorded from them (the offline source);
* ``observations`` -- states to observations, as robomimic's ``dataset_states_to_obs``:
  both cameras, proprioception and the train/valid filter keys, readable by robomimic's
  ``SequenceDataset``;
* ``models`` -- the RepL module (patch embedding, FiLM-conditioned ConvMixer, MESH over
  Sinkhorn, slot embeddings), the ResNet18 encoders of BeT and Diffusion Policy, and the
  four pipelines as specs (``policy``: either encoder per camera, proprioception, the
  shared BeT or Diffusion Policy head of ``reap.core.nn.heads``);
* ``dataset`` -- training windows (two frames, padded as robomimic's ``SequenceDataset``);
* ``train`` -- behavioural cloning of one pipeline on one task, one seed (``model.pt``);
* ``cli`` (``reap ch7a-*``), ``config`` (what the rules derive from ``config["ch7a"]``) and
  ``benchmark`` (robosuite's step rate with and without the cameras).

The rollouts in robosuite, Table 7.1 and the slot figures build on this; until they exist the report lists chapter 7 as pending.
"""

TITLE = "Chapter 7a: interpretable representations on robomimic (data and training)"
SUMMARY = (
    "robomimic's Lift, Can and Square in robosuite: proficient-human datasets from robomimic's "
    "registry where the machine is online, scripted OSC demonstrations in the same raw layout "
    "where it is not, then both cameras rendered from the recorded states."
)
CAPTIONS: dict[str, str] = {}

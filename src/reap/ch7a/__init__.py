"""Chapter 7a: the interpretable RepL module on robomimic Lift, Can and Square (Table 7.1, Figs 7.6-7.9).

* ``tasks`` -- the three tasks, their robosuite environments, robomimic registry keys and figures;
* ``env`` -- robosuite environments made from robomimic's ``env_args``, seeded resets,
  replay of recorded states, CPU-friendly rendering;
* ``download`` -- robomimic's proficient-human raw datasets from its own registry, cached
  and checked (the online source);
* ``experts`` and ``generate`` -- scripted OSC waypoint experts and the raw robomimic files
  recorded from them (the offline source);
* ``source`` -- the ``data_source`` record (download: URL and SHA-256; generated: seed)
  that the data, training and evaluation records carry, and ``auto``'s kept choice;
* ``observations`` -- states to observations, as robomimic's ``dataset_states_to_obs``:
  both cameras, proprioception and the train/valid filter keys, readable by robomimic's
  ``SequenceDataset``;
* ``models`` -- the RepL module (patch embedding, FiLM-conditioned ConvMixer, MESH over
  Sinkhorn, slot embeddings), the ResNet18 encoders of BeT and Diffusion Policy, and the
  four pipelines as specs (``policy``: either encoder per camera, proprioception, the
  shared BeT or Diffusion Policy head of ``reap.core.nn.heads``);
* ``dataset`` -- training windows (two frames, padded as robomimic's ``SequenceDataset``);
* ``train`` -- behavioural cloning of one pipeline on one task, one seed (``model.pt``);
* ``evaluate`` -- rollouts from seeded initial states shared by every pipeline, the task's
  own success check, episode 0's frames and slot plans;
* ``analysis`` -- Table 7.1 (paired RepL-vs-ResNet18 tests) and the slot figures;
  ``findings`` -- the thesis's non-inferiority claim, tested;
* ``cli`` (``reap ch7a-*``), ``config`` (what the rules derive from ``config["ch7a"]``) and
  ``benchmark`` (robosuite's step rate with and without the cameras, the pipelines' speed).
"""

TITLE = "Chapter 7a: interpretable representations on robomimic Lift, Can and Square"
SUMMARY = (
    "robomimic's Lift, Can and Square in robosuite: proficient-human datasets from robomimic's "
    "registry where the machine is online, scripted OSC demonstrations in the same raw layout "
    "where it is not, then both cameras rendered from the recorded states. BeT and Diffusion "
    "Policy with their ResNet18 encoders or the RepL module, three seeds each, rolled out from "
    "initial states shared by every pipeline."
)
CAPTIONS = {
    "table_7_1": "Table 7.1",
    "fig_7_6": "Fig 7.6: Lift, the three highest-scoring patches of each RepL slot at one timestep.",
    "fig_7_7": "Fig 7.7: Can, the three highest-scoring patches of each RepL slot at one timestep.",
    "fig_7_8": "Fig 7.8: Square, the three highest-scoring patches of each RepL slot at one timestep.",
    "fig_7_9": "Fig 7.9: one RepL slot's highest-scoring patches across an episode.",
}

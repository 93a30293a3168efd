"""Chapter 7b: goal-conditioned mushroom picking (thesis §7, Tables 7.2 and 7.3).

Several mushrooms are in view and the policy must pick the one it is told, given once as
a pixel near the target's centre in the first frame and tracked from frame to frame.

- ``goal``: the tracked target pixel (OpenCV's Boosting tracker, as the thesis used) and
  the three ways the thesis feeds it to a policy: a red cross drawn on the image, the
  normalised pixel coordinates, and an inverse distance map as a fourth image channel
  (eq. 7.9).
- ``scene``: several mock-ups in chapter 5's simulator, each on its own root; outcomes
  picked / wrong mushroom / missed.
- ``data``: the expert's demonstrations with the tracked and the true pixel per frame.
- ``models``: DP, ModifiedDP (RepL, three slots) and DP without frames, per goal mode.
- ``dataset``, ``train``: training windows and behavioural cloning (``reap.core.nn.fit``).
- ``evaluate``: rollouts on shared scenes, the tracker fed at the camera rate.
- ``analysis``, ``figures``: Tables 7.2 and 7.3, Fig 7.5, the tracker-drift figure and
  Figs 7.10-7.11 (ModifiedDP's slots with the pixel drawn and as coordinates).
"""

TITLE = "Chapter 7b: goal-conditioned mushroom picking"
SUMMARY = (
    "Chapter 5's xArm scene with several mock-ups, each on its own adhesive root; the target "
    "is given as a pixel near its cap in the first frame and followed by OpenCV's Boosting "
    "tracker on the rendered frames. Diffusion Policy behind ResNet18 or the RepL module "
    "(three slots), and DP without frames, given the pixel drawn, as coordinates or as a "
    "distance-map channel, three seeds each, rolled out on shared scenes."
)
CAPTIONS = {
    "table_7_2": "Table 7.2 (and Table 7.3's layout)",
    "fig_7_5": "Fig 7.5: the target pixel drawn on a frame, and its distance-map channel.",
    "fig_7_drift": "The Boosting tracker's drift: tracked against true target pixel during rollouts.",
    "fig_7_10": "Fig 7.10: each RepL slot's highest-scoring patches at one step, pixel drawn (top) vs coordinates.",
    "fig_7_11": "Fig 7.11: one RepL slot across an episode, pixel drawn (top) vs coordinates.",
}

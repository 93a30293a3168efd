"""Chapter 7b: goal-conditioned mushroom picking (thesis §7, Tables 7.2 and 7.3).

Several mushrooms are in view and the policy must pick the one it is told, given once as
a pixel near the target's centre in the first frame and tracked from frame to frame.

- ``goal``: the tracked target pixel (OpenCV's Boosting tracker, as the thesis used) and
  the three ways the thesis feeds it to a policy: a red cross drawn on the image, the
  normalised pixel coordinates, and an inverse distance map as a fourth image channel
  (eq. 7.9).
"""

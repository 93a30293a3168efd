"""Chapter 7a's networks: the interpretable RepL module (``repl``) and its ResNet18 conditioning (``resnet``)."""

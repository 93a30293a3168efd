"""Chapter 4's networks: the convolutional VAE, the MLP head and the VAE-BC policy."""

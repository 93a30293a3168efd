"""Networks: the chapter-4 convolutional VAE with its behavioural-cloning head."""

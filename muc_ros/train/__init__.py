"""Training the fusion networks: datasets, losses, the training loop and its config."""

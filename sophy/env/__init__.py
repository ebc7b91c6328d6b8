"""The race environment (layer 2): features, rewards, delays, the batched and gymnasium APIs."""

"""ViTAL detector and DQN lander."""

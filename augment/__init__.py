"""Channel-aware augmentation and weather transforms."""

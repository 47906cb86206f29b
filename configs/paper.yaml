# The paper's recipe on synthetic data: 914 frames, split 80/10/10, augmentation growing the
# dataset about 7.5x with augment's defaults (flips, salt-and-pepper, the paper's modality
# activation cases, fog and brightness on the copies with every sensor on: docs/augment.md),
# `artuga train --preset tiny` with its defaults, evaluated on a separately simulated held-out capture
# (Tables II and III: ablation, weather).
#   artuga pipeline configs/paper.yaml --out paper
frames: 914
test_frames: 200
seed: 0
workers: 2
size: 160
copies: null     # augment's default: 6,890 images from 914, as in the paper
preset: tiny
epochs: null     # train's default for the preset
patience: 30
ablation: true
weather: true

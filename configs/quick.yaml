# A few-minute smoke run of every stage (used in docs; the tests use an even smaller one).
frames: 60
test_frames: 20
epochs: 2
copies: 1
ablation: false
weather: false

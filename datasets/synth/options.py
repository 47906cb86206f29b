"""Options of `artuga synth` (one declaration each: the command's defaults are read from here).

Light on purpose (numpy only inside a method): the command module imports it at load time.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SynthConfig:
    """What `artuga synth` simulates: frames, the seed, the visual camera size (W, H), the fraction of
    negative frames, and whether it is an extrinsic-calibration capture."""

    frames: int
    seed: int = 0
    visual_size: tuple[int, int] = (720, 540)
    negatives: float = 0.15
    calibration: bool = False  # artuga synth --calibration: every frame a 'calibration' view (negatives unused)

    def plan(self) -> list[str]:
        """Intent per frame: 'positive', 'out_of_view' or 'covered' (exactly round(negatives * frames)
        negatives, a quarter of them covered), shuffled by the seed."""
        if self.calibration:
            return ["calibration"] * self.frames
        n_neg = int(round(self.negatives * self.frames))
        n_cov = n_neg // 4
        intents = ["covered"] * n_cov + ["out_of_view"] * (n_neg - n_cov) + ["positive"] * (self.frames - n_neg)
        import numpy as np

        order = np.random.default_rng([self.seed, 0x5EED]).permutation(self.frames)
        return [intents[i] for i in order]

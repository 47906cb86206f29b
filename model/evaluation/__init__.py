"""Model evaluation under test conditions: sensor failure, ablation, weather, altitude bands.

Owns `artuga eval --model` as a library: ``conditions`` (the rows of the paper's Tables II
and III, the images a model sees under each, run through the one inference path) and
``run`` (:func:`evaluate_model`: options in, rows and an output folder out). May import
artuga.core, artuga.datasets, artuga.metrics, artuga.augment (the weather transforms) and
the rest of artuga.model; never the command layer, and it prints nothing but progress.
"""

from artuga.model.evaluation.run import RUN_FILE, ModelEval, evaluate_model
from artuga.model.options import ModelEvalOptions

__all__ = ["RUN_FILE", "ModelEval", "ModelEvalOptions", "evaluate_model"]

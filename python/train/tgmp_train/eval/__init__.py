"""tgmp_train.eval: the paper's evaluation metrics, tables and figures for any trained policy.

* :mod:`~tgmp_train.eval.success`: success rates with Wilson score intervals;
* :mod:`~tgmp_train.eval.naturalness`: MMD between joint-position clips of a policy and the motion data;
* :mod:`~tgmp_train.eval.diversity`: PCA, the silhouette score by terrain, t-SNE;
* :mod:`~tgmp_train.eval.smoothness`: joint torque and acceleration statistics;
* :mod:`~tgmp_train.eval.trials`: running evaluation trials in the environment's evaluation mode;
* :mod:`~tgmp_train.eval.report`: the command ``python -m tgmp_train.eval.report`` that writes the tables
  (Markdown, in the layout of the paper's success-rate table) and the PNG figures.

The metric modules need neither the environment nor the compiled ``tgmp`` bindings; running trials does.
"""

from tgmp_train.eval.diversity import fit_pca, silhouette_samples, silhouette_score, terrain_diversity
from tgmp_train.eval.errors import EvalError, EvalInputError, PolicySourceError, RolloutFileError
from tgmp_train.eval.metrics import MethodReport, MetricsConfig, evaluate_rollouts
from tgmp_train.eval.naturalness import clip_mmd, median_heuristic, mmd2
from tgmp_train.eval.rollouts import MethodRollouts, TerrainRollouts, load_reference, save_reference
from tgmp_train.eval.smoothness import smoothness
from tgmp_train.eval.success import SuccessRate, success_rate, wilson_interval
from tgmp_train.eval.terrains import ALL_TERRAINS, EVAL_TERRAINS, TABLE_COLUMNS

__all__ = [
    "ALL_TERRAINS",
    "EVAL_TERRAINS",
    "TABLE_COLUMNS",
    "EvalError",
    "EvalInputError",
    "MethodReport",
    "MethodRollouts",
    "MetricsConfig",
    "PolicySourceError",
    "RolloutFileError",
    "SuccessRate",
    "TerrainRollouts",
    "clip_mmd",
    "evaluate_rollouts",
    "fit_pca",
    "load_reference",
    "median_heuristic",
    "mmd2",
    "save_reference",
    "silhouette_samples",
    "silhouette_score",
    "smoothness",
    "success_rate",
    "terrain_diversity",
    "wilson_interval",
]

"""Optuna's fANOVA importances with the forest's marginal variances computed in NumPy.

``FanovaEvaluator`` is ``optuna.importance.FanovaImportanceEvaluator`` - the same trials, the same
search-space transform, the same forest with the same seed, the same normalisation - with
Optuna's pure-Python walk of each tree once per split midpoint replaced by arithmetic on the
trees' leaves (each leaf a box of the transformed space with a value and a volume): the same sums
in another order, so the importances agree to rounding (tests/analysis/test_fanova.py checks them
against Optuna's own evaluator). docs/decisions/analysis.md derives the arithmetic.

It uses one private attribute of Optuna 4.9 (pinned in pyproject.toml): the evaluator's
``_evaluator``, the object fitted on the transformed trials (``fit(X, y, search_spaces,
column_to_encoded_columns)``, ``get_importance(column) -> (mean, std)``); a parameter encoded
in several columns (a categorical one) is left to Optuna's own computation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from optuna.importance import FanovaImportanceEvaluator
from sklearn.ensemble import RandomForestRegressor

if TYPE_CHECKING:
    from optuna.importance._fanova._fanova import _Fanova

N_TREES = 64
MAX_DEPTH = 64


class _LeafBoxes:
    """One fitted tree as its leaves: ``lower`` / ``upper`` (n_leaves x n_features) box bounds
    in the search space (a leaf holds x with lower < x <= upper along every split feature),
    ``values`` (n_leaves,) predictions, ``volumes`` (n_leaves,) box volumes; ``splits[f]`` the
    sorted distinct thresholds on feature f."""

    def __init__(self, tree, search_spaces: np.ndarray) -> None:
        n_nodes, n_features = tree.node_count, search_spaces.shape[0]
        left, right, feature, threshold = (
            tree.children_left,
            tree.children_right,
            tree.feature,
            tree.threshold,
        )
        lower = np.empty((n_nodes, n_features))
        upper = np.empty((n_nodes, n_features))
        lower[0], upper[0] = search_spaces[:, 0], search_spaces[:, 1]
        for node in range(
            n_nodes
        ):  # scikit-learn numbers nodes depth first: a parent before its children
            f = feature[node]
            if f < 0:
                continue
            for child in (left[node], right[node]):
                lower[child], upper[child] = lower[node], upper[node]
            upper[left[node], f] = threshold[node]
            lower[right[node], f] = threshold[node]
        leaves = feature < 0
        self.lower, self.upper = lower[leaves], upper[leaves]
        self.values = np.asarray(tree.value, dtype=float).reshape(n_nodes, -1)[leaves, 0]
        self.volumes = np.prod(self.upper - self.lower, axis=1)
        self.splits = [np.unique(threshold[feature == f]) for f in range(n_features)]
        self.search_spaces = search_spaces
        mean = np.average(self.values, weights=self.volumes)
        self.variance = float(np.average((self.values - mean) ** 2, weights=self.volumes))

    def marginal_variance(self, f: int) -> float:
        """The variance of the tree's marginal prediction of feature ``f`` over its split
        midpoints, as Optuna's ``_FanovaTree.get_marginal_variance([f])`` defines it."""
        edges = np.concatenate(
            ([self.search_spaces[f, 0]], self.splits[f], [self.search_spaces[f, 1]])
        )
        midpoints, sizes = 0.5 * (edges[1:] + edges[:-1]), edges[1:] - edges[:-1]
        lo, hi = self.lower[:, f], self.upper[:, f]
        inside = (lo[None, :] < midpoints[:, None]) & (
            midpoints[:, None] <= hi[None, :]
        )  # (midpoints x leaves)
        weights = self.volumes / (hi - lo)
        mass = inside @ weights
        prediction = (inside @ (weights * self.values)) / mass
        point_weights = mass * sizes
        mean = np.average(prediction, weights=point_weights)
        return max(float(np.average((prediction - mean) ** 2, weights=point_weights)), 0.0)


class _ForestMarginals:
    """What Optuna's evaluator fits and asks (``fit``, ``get_importance``), computed on leaf boxes."""

    def __init__(self, seed: int | None) -> None:
        self._forest = RandomForestRegressor(
            n_estimators=N_TREES,
            max_depth=MAX_DEPTH,
            min_samples_split=2,
            min_samples_leaf=1,
            random_state=seed,
        )
        self._trees: list[_LeafBoxes] = []
        self._columns: list[np.ndarray] = []
        self._fit_args: tuple = ()
        self._optuna: _Fanova | None = (
            None  # Optuna's own, for a parameter of several columns, fitted when first asked
        )

    def fit(
        self,
        X: np.ndarray,
        y: np.ndarray,
        search_spaces: np.ndarray,
        column_to_encoded_columns: list[np.ndarray],
    ) -> None:
        self._forest.fit(X, y)
        self._trees = [_LeafBoxes(e.tree_, search_spaces) for e in self._forest.estimators_]
        self._columns = list(column_to_encoded_columns)
        if all(t.variance == 0 for t in self._trees):
            raise RuntimeError(
                "Encountered zero total variance in all trees."
            )  # Optuna's error, as it raises it
        self._fit_args, self._optuna = (X, y, search_spaces, column_to_encoded_columns), None

    def get_importance(self, feature: int) -> tuple[float, float]:
        columns = np.atleast_1d(self._columns[feature])
        if columns.size != 1:  # a one-hot encoded parameter: Optuna's own walk over several columns
            return self._optuna_importance(feature)
        fractions = np.array(
            [
                t.marginal_variance(int(columns[0])) / t.variance
                for t in self._trees
                if t.variance > 0
            ]
        )
        return float(fractions.mean()), float(fractions.std())

    def _optuna_importance(self, feature: int) -> tuple[float, float]:
        if self._optuna is None:
            from optuna.importance._fanova._fanova import _Fanova

            self._optuna = _Fanova(
                n_trees=N_TREES,
                max_depth=MAX_DEPTH,
                min_samples_split=2,
                min_samples_leaf=1,
                seed=self._forest.random_state,
            )
            self._optuna.fit(*self._fit_args)
        return self._optuna.get_importance(feature)


class FanovaEvaluator(FanovaImportanceEvaluator):
    """``optuna.importance.FanovaImportanceEvaluator(seed=seed)`` (64 trees, depth 64), its trees'
    marginal variances computed by ``_LeafBoxes``; use it wherever that evaluator goes
    (``optuna.importance.get_param_importances(study, evaluator=FanovaEvaluator(seed=0))``)."""

    def __init__(self, *, seed: int | None = None) -> None:
        super().__init__(n_trees=N_TREES, max_depth=MAX_DEPTH, seed=seed)
        # Optuna's private fitted object, replaced by one with the same two methods
        self._evaluator = _ForestMarginals(seed)  # type: ignore[assignment]

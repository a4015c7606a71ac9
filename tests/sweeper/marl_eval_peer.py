"""Run by marl-eval's own venv (``.venv-marl-eval/bin/python``, made by
``benchmarks/peers/marl_eval/setup.sh``), never by the project's: marl-eval's loading, normalisation
and score matrices on a ``sweeper export --format marl-eval`` file, then rliable's IQM and mean on
them, as marl-eval's README does. Imports nothing of the project.

    .venv-marl-eval/bin/python tests/sweeper/marl_eval_peer.py finals.json

prints one JSON document: per environment (suite) its evaluation interval, and per algorithm
(method) the shape of its (runs x tasks) matrix, the IQM and mean of the normalised and of the raw
absolute metrics, and the IQM of the normalised evaluations at each logged step.
"""

from __future__ import annotations

import copy
import json
import sys

from marl_eval.utils.data_processing_utils import create_matrices_for_rliable, data_process_pipeline
from rliable import metrics

METRICS = ["episode_return"]


def main(path: str) -> dict:
    with open(path) as f:
        raw = json.load(f)
    out: dict = {}
    for env in raw:
        # one pipeline per environment: create_matrices_for_rliable rewrites the shared "extra" in place
        processed = data_process_pipeline(raw_data=copy.deepcopy(raw), metrics_to_normalize=METRICS)
        if "extra" not in processed:  # marl-eval printed why and handed back the raw data
            raise SystemExit(f"marl-eval could not process {path}")
        scores, curves = create_matrices_for_rliable(
            data_dictionary=processed, environment_name=env, metrics_to_normalize=METRICS
        )
        methods = {}
        for method, matrix in scores["mean_norm_episode_return"].items():
            curve = curves["mean_norm_episode_return"][method]
            rawm = scores["mean_episode_return"][method]
            methods[method] = {
                "shape": list(matrix.shape),
                "iqm": float(metrics.aggregate_iqm(matrix)),
                "mean": float(metrics.aggregate_mean(matrix)),
                "raw_iqm": float(metrics.aggregate_iqm(rawm)),
                "raw_mean": float(metrics.aggregate_mean(rawm)),
                "curve_iqm": [
                    float(metrics.aggregate_iqm(curve[..., k])) for k in range(curve.shape[-1])
                ],
            }
        out[env] = {
            "evaluation_interval": float(curves["extra"]["evaluation_interval"]),
            "matrices": sorted(k for k in scores),
            "methods": methods,
        }
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1])))

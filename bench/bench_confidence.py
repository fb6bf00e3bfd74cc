"""How well wall confidence ranks true walls above false ones on cluttered simulated surveys.

    python -m bench.bench_confidence                       # unseen seeds: 7000-7003 and 8000 + k per site
    python -m bench.bench_confidence --seeds 9000,9001 --sites ""
    python -m bench.bench_confidence --seeds 7600,7601 --first-site-seed 8600     # seeds held out

Every case is `realistic_spec(seed, storeys, site)` (engine/sim/scanner.py), simulated once and cached
like bench/bench_realistic.py, run with default Params; each detected wall is true when
engine.evaluate.matched_walls pairs it with a truth wall, false otherwise (clutter, stubs, duplicates,
walls outside the building). Prints per case the walls (true/false), the median confidence of each,
and the ROC AUC of confidence for true against false walls (the chance that a random true wall scores
above a random false one; ties count half), then the AUC of all cases' walls pooled. Target: >= 0.9.
Confidence is calibrated by engine/confidence.py; tune it on other seeds than the ones reported.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def roc_auc(scores, labels) -> float:
    """Area under the ROC curve of `scores` for boolean `labels` (Mann-Whitney U over the pairs,
    ties counting half); nan when either class is empty."""
    from scipy.stats import rankdata
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    n_true, n_false = int(labels.sum()), int((~labels).sum())
    if n_true == 0 or n_false == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - n_true * (n_true + 1) / 2) / (n_true * n_false))


def case_walls(seed: int, site: str | None, storeys: int, cache: str):
    """(confidences, is-true labels, seconds of the run) of one case's detected walls."""
    from bench.bench_realistic import simulate_case
    from cloud2ifc.engine.evaluate import matched_walls
    from cloud2ifc.engine.params import Params
    from cloud2ifc.engine.pipeline import run
    cloud, truth, _ = simulate_case(seed, site, storeys, True, cache)
    t0 = time.perf_counter()
    state = run(cloud, Params())
    seconds = time.perf_counter() - t0
    pairs = matched_walls(state.building, truth)
    walls = state.building.walls
    return (np.array([w.confidence for w in walls]), np.array([w.id in pairs for w in walls]), seconds)


def main() -> None:
    from cloud2ifc.engine.sim.scanner import SITES
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="7000,7001,7002,7003", help="realistic seeds (their site drawn)")
    ap.add_argument("--sites", default=",".join(SITES), help="sites, one seed (first site seed + k) each")
    ap.add_argument("--first-site-seed", type=int, default=8000, help="the seed of the first site's case")
    ap.add_argument("--storeys", type=int, default=2)
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "cloud2ifc-bench-realistic"))
    args = ap.parse_args()
    cases = [(int(s), None) for s in args.seeds.split(",") if s]
    cases += [(args.first_site_seed + k, s) for k, s in enumerate(x for x in args.sites.split(",") if x)]
    print(" seed site          walls true false  conf. true false   AUC   run s", flush=True)
    pooled_scores, pooled_labels = [], []
    for seed, site in cases:
        scores, labels, seconds = case_walls(seed, site, args.storeys, args.cache)
        pooled_scores.append(scores)
        pooled_labels.append(labels)
        med = lambda x: float(np.median(x)) if len(x) else float("nan")  # noqa: E731
        print(f"{seed:>5} {site or 'drawn':<13} {len(labels):>5} {labels.sum():>4} {(~labels).sum():>5}  "
              f"      {med(scores[labels]):.2f}  {med(scores[~labels]):.2f}  {roc_auc(scores, labels):.3f}"
              f" {seconds:6.1f}", flush=True)
    scores, labels = np.concatenate(pooled_scores), np.concatenate(pooled_labels)
    print(f"pooled: {len(labels)} walls, {labels.sum()} true, {(~labels).sum()} false; ROC AUC "
          f"{roc_auc(scores, labels):.3f}")
    # calibration: the share of true walls among those given a confidence in each band
    edges = (0.0, 0.3, 0.5, 0.7, 0.9, 1.01)
    bands = np.digitize(scores, edges[1:-1])
    print("confidence band   walls  share true")
    for k in range(len(edges) - 1):
        inside = bands == k
        share = f"{labels[inside].mean():.2f}" if inside.any() else "  - "
        print(f"  {edges[k]:.1f} - {min(edges[k + 1], 1.0):.1f}       {inside.sum():>5}  {share}")


if __name__ == "__main__":
    main()

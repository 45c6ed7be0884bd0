"""Reproduce the paper's experiments (and the hand-over ablation) with one command each.

python -m sb3_supervised.experiments lunar --seeds 0 1 2 --jobs 2 --out results
"""

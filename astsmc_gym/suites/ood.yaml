# 100 out-of-distribution episodes (plants and perturbations outside the randomized ranges).
# Test seeds: never train or validate on them.
name: ood
scenario: ood
seeds: {start: 2000000, count: 100}

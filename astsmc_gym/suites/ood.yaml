# 100 out-of-distribution episodes (plants and perturbations outside the randomized ranges).
# Test seeds: never train or validate on them.
name: ood
scenario: ood
seeds: {start: 2000000, count: 100}
tv_budget: {max: 56, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

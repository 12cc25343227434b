# Validation twin of randomized-test: 100 episodes of the randomized scenario from the
# validation range (900 000-999 999), disjoint from training and from every test suite.
# Training validates on its first 16 (eval_episodes); tuning uses all 100.
name: randomized-validation
scenario: randomized
seeds: {start: 900000, count: 100}
tv_budget: {max: 27, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

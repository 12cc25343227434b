# 100 episodes of the randomized scenario. These seeds are test seeds: never train or
# validate on them (astsmc_gym.suites.check_training_seeds enforces it).
name: randomized-test
scenario: randomized
seeds: {start: 1000000, count: 100}
tv_budget: {max: 27, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

# 100 episodes of smooth references within the actuator's reach (min-jerk moves and sines) on
# randomized plants and perturbations, ideal sensing. Test seeds: never train or validate on them.
name: tracking-test
scenario: tracking
seeds: {start: 3000000, count: 100}
tv_budget: {max: 4, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

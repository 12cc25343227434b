# Validation twin of tracking-test: 100 episodes from the validation range.
name: tracking-validation
scenario: tracking
seeds: {start: 920000, count: 100}
tv_budget: {max: 4, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

# Validation twin of realistic-test: 100 episodes from the validation range.
name: realistic-validation
scenario: realistic
seeds: {start: 930000, count: 100}
tv_budget: {max: 110, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

# Validation twin of ood: 100 episodes from the validation range.
name: ood-validation
scenario: ood
seeds: {start: 910000, count: 100}
tv_budget: {max: 56, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

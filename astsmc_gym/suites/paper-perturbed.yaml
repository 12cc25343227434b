# The paper's perturbed case (Table 3): one deterministic episode (its seed is a test seed like all suite seeds).
name: paper-perturbed
scenario: paper-perturbed
seeds: [3000001]
tv_budget: {max: 10, reason: "3 x ASTSMC's TV(u) on this one-episode suite, rounded up: the paper's controller's smoothness, with room for a faster loop"}

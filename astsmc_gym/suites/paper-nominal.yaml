# The paper's nominal case (Table 2): one deterministic episode (its seed is a test seed like all suite seeds).
name: paper-nominal
scenario: paper-nominal
seeds: [3000000]
tv_budget: {max: 16, reason: "3 x ASTSMC's TV(u) on this one-episode suite, rounded up: the paper's controller's smoothness, with room for a faster loop"}

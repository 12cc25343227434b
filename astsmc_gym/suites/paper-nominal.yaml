# The paper's nominal case (Table 2): one deterministic episode (its seed is a test seed like all suite seeds).
name: paper-nominal
scenario: paper-nominal
seeds: [3000000]

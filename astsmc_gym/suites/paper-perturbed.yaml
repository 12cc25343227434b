# The paper's perturbed case (Table 3): one deterministic episode (its seed is a test seed like all suite seeds).
name: paper-perturbed
scenario: paper-perturbed
seeds: [3000001]

# Validation during training: 16 episodes of the randomized scenario. Seeds from the
# validation range (900 000-999 999), disjoint from training and from every test suite.
name: randomized-validation
scenario: randomized
seeds: {start: 900000, count: 16}

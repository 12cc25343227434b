# 100 episodes of tracking and steps with a real arm's sensing and actuation: measurement
# noise, a 0.01 deg encoder, 0-2 periods of input delay, input-gain uncertainty and actuator
# lag. Test seeds: never train or validate on them.
name: realistic-test
scenario: realistic
seeds: {start: 4000000, count: 100}
tv_budget: {max: 110, reason: "3 x ASTSMC's mean TV(u) on the validation twin, rounded up: the paper's controller's smoothness, with room for a faster loop"}

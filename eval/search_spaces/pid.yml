# Search space of `astsmc-tune pid`: the per-joint gains of
# astsmc_baselines.classical.PID(kp, ki, kd, feedforward=True), one value per joint (1, 2, 3).
# Each parameter is sampled per joint between low and high, on a log scale when log is true
# (log needs low > 0). Keys: method, params; per parameter: low, high, log (optional, false).
#
# The ranges hold the shipped PID (Kp = 0.857, 0.867, 0.880 V/deg; Ki = 2.86, 3.36, 16.1 V/(deg s);
# Kd = 0.040, 0, 0.0021 V s/deg) and the 4x faster PID.from_bandwidth([40, 32, 220])
# (Kp = 13.7, 2.49, 14.1; Ki = 183, 32.9, 1033; Kd = 0.297, 0, 0.050) inside: the low bounds
# are 17x (kp), 28x (ki) below the shipped gains, the high bounds at least 3.5x (kp), 4.8x (ki)
# and 4x (kd) above the 4x faster ones. Kd's low bound 1e-5 V s/deg stands for "no D term"
# (joint 2's shipped Kd = 0): at 1e-5 the D term is below 1 mV for any rate under 100 deg/s.
# Kd's high bounds follow each joint's input gain a = (350, 2362, 10310) deg/s^2/V: per period
# (dt = 1 ms) the D term removes the fraction a Kd dt of a rate error, and past a Kd dt ~ 2 the
# discrete loop chatters from +u_max to -u_max (TV(u) ~ 20 000 V/s). The highs,
# a Kd dt = (0.70, 1.18, 2.06), reach that edge on joint 3 and come close on joint 2.
method: pid
params:
  kp:  # proportional gain [V/deg]
    low: [0.05, 0.05, 0.05]
    high: [50.0, 50.0, 50.0]
    log: true
  ki:  # integral gain [V/(deg s)]
    low: [0.1, 0.1, 0.1]
    high: [5000.0, 5000.0, 5000.0]
    log: true
  kd:  # derivative gain on the error's rate [V s/deg]
    low: [1.0e-5, 1.0e-5, 1.0e-5]
    high: [2.0, 0.5, 0.2]
    log: true

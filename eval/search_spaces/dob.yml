# Search space of `astsmc-tune dob`: the per-joint bandwidths of
# astsmc_baselines.dob.DOBServo(wc, wo), one value per joint (1, 2, 3), on a log scale.
# Keys: method, params; per parameter: low, high, log (optional, false).
#
# wc [rad/s]: the servo's double pole (kp = wc^2, kd = 2 wc); wo [rad/s]: the observer's double
# pole (l1 = 2 wo, l2 = wo^2). The ranges hold the defaults DOB_BANDWIDTHS
# (wc = 30, 30, 90; wo = 90, 90, 270) a decade above the low bounds and at least 3x below the
# high ones. The highs stay inside the 1 kHz discretisation: the observer's explicit Euler step
# has the factor 1 - l1 dt = 1 - 2 wo dt, which leaves (-1, 1) at wo dt = 1 (wo = 1000 rad/s);
# wo = 900 rad/s on joint 3 comes close, and wc dt <= 0.3.
method: dob
params:
  wc:  # servo bandwidth [rad/s]
    low: [3.0, 3.0, 9.0]
    high: [100.0, 100.0, 300.0]
    log: true
  wo:  # observer bandwidth [rad/s]
    low: [9.0, 9.0, 27.0]
    high: [300.0, 300.0, 900.0]
    log: true

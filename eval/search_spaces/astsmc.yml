# Search space of `astsmc-tune astsmc`: the paper's ASTSMC (astsmc_baselines.smc.ASTSMC) with
# its four gains tuned per joint (1, 2, 3), on a log scale. Table 1's gains, n = 2 1/s,
# mu = (25, 150, 350), eta = (25, 100, 100) and kappa = 2 1/deg^2 (degree units), lie inside
# every range, at least a decade from each bound.
#
# n [1/s]: the sliding surface s = e_d + n e (its slope; the error decays as exp(-n t) on s = 0).
# mu [deg^0.5/s^1.5] and eta [deg/s^3]: the super-twisting gains in the units of ds/dt
# (ds/dt = ... - mu |s|^0.5 sign(s) - z, dz/dt = eta sign(s)).
# kappa [1/deg^2]: the adaptation gain of db_hat/dt = -kappa theta_d s; its low bound holds the
# radian reading 6.09e-4 (astsmc-slow-adaptation) too.
method: astsmc
params:
  n:
    low: [0.2, 0.2, 0.2]
    high: [50.0, 50.0, 50.0]
    log: true
  mu:
    low: [1.0, 5.0, 10.0]
    high: [1000.0, 5000.0, 10000.0]
    log: true
  eta:
    low: [1.0, 3.0, 3.0]
    high: [1000.0, 3000.0, 3000.0]
    log: true
  kappa:
    low: [1.0e-4, 1.0e-4, 1.0e-4]
    high: [100.0, 100.0, 100.0]
    log: true

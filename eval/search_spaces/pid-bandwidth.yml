# astsmc-tune pid-bandwidth: the PID with feed-forward, its gains placed by
# astsmc_baselines.classical.pid_gains on the nominal model at bandwidth w per joint [rad/s]
# (the shipped pid-conservative's design, PID_BANDWIDTH = (10, 8, 55) rad/s). One physical
# parameter per joint instead of three gains: the same trial budget explores it far better.
method: pid-bandwidth
params:
  w: {low: [2.0, 2.0, 10.0], high: [200.0, 200.0, 1000.0], log: true}   # [rad/s]

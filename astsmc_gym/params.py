r"""The paper's plant constants (Tran et al. 2020, eq. 1 and Section 5), in the paper's units.

Each joint obeys

.. math:: \ddot\theta_i = a_i u_i + b_i \dot\theta_i + c_i \theta_i + f_i(t)

with :math:`\theta` in deg, :math:`u` in V and :math:`f` in deg/s^2. The printed line
"c_1 = -0.008, b_2 = -0.0001, b_3 = -0.01" is a typo for c_1, c_2, c_3 (docs/paper-notes.md).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "B_NOMINAL",
    "B_PERTURBED",
    "DT",
    "ENVELOPE_DEG",
    "N_JOINTS",
    "U_MAX",
    "A",
    "C",
]

N_JOINTS = 3  #: number of (decoupled) joints

A = np.array([350.0, 2362.0, 10310.0])  #: input gain a_i [deg/s^2/V]
B_NOMINAL = np.array([-16.0, -140.0, -143.0])  #: nominal velocity coefficient b_i [1/s]
B_PERTURBED = np.array([-50.0, -200.0, -253.0])  #: perturbed velocity coefficient b_i [1/s]
C = np.array([-0.008, -0.0001, -0.01])  #: position coefficient c_i [1/s^2]

DT = 1e-3  #: default control period [s] (1 kHz)
U_MAX = 10.0  #: default actuator saturation [V]
ENVELOPE_DEG = 720.0  #: |theta| beyond this terminates the episode as a failure [deg]

for _arr in (A, B_NOMINAL, B_PERTURBED, C):
    _arr.setflags(write=False)

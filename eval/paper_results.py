"""The paper's own numbers (Tran et al. 2020), the only figures typed in anywhere: RMS of the
tracking error [deg] per joint for a step reference, Tables 2 (nominal) and 3 (perturbed).
"""

from __future__ import annotations

__all__ = ["PAPER_RMS_DEG"]

PAPER_RMS_DEG: dict[str, dict[str, list[float]]] = {
    "nominal": {  # Table 2
        "STSMC": [1.9854, 1.1817, 1.9440],
        "ASTSMC": [2.0762, 0.9788, 1.6452],
    },
    "perturbed": {  # Table 3
        "STSMC": [1.9348, 1.1534, 1.8105],
        "ASTSMC": [1.7662, 0.9971, 1.5485],
    },
}

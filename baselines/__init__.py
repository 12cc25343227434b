"""Fixed control-theory policies for ThreeDofArm-v0 (the paper's STSMC and ASTSMC, classical references)."""

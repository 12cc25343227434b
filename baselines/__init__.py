"""Fixed control-theory policies for ThreeDofArm-v0 (import name ``astsmc_baselines``): the
paper's STSMC and ASTSMC, classical rivals and the paper's stability analysis.
"""

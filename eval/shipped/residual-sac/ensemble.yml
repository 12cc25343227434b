combine: mean
members:
- seed_0/model.zip
- seed_1/model.zip
- seed_2/model.zip
- seed_3/model.zip
seeds:
- 0
- 1
- 2
- 3
command: astsmc-train --algo sac --seeds 0 1 2 3 --out runs/residual-sac

"""``python -m astsmc_train``: the same as ``astsmc-train``."""

from astsmc_train.cli import main

raise SystemExit(main())

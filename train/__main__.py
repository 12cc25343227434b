"""``python -m train``: the same as ``astsmc-train``."""

from train.cli import main

raise SystemExit(main())

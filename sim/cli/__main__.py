"""``python -m sim.cli``: the same as the ``regrasp`` console script."""

from sim.cli import main

raise SystemExit(main())

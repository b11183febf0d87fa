"""``python -m dqjax.cli``: the command line."""

from . import main

raise SystemExit(main())

"""``python -m workflows`` is the ``grain2biot`` command."""
from .cli import main

raise SystemExit(main())

"""``python -m handtrack.cli``: the ``handtrack`` command."""

from . import main

raise SystemExit(main())

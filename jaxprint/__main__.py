"""``python -m jaxprint``: the same as the ``jaxprint`` command."""

from .cli.main import main

raise SystemExit(main())

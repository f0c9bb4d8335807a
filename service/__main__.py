"""``python -m mavkin``: the same as the ``mavkin`` command."""

import sys

from mavkin.commands.cli import main

sys.exit(main())

"""``python -m cdci_gen`` is the ``cdci-gen`` command."""

import sys

from cdci_gen.cli import main

sys.exit(main())

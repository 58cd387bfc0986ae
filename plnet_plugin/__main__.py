"""``python -m plnet_plugin`` runs the ``plnet`` command line."""

import sys

from plnet_plugin.cli import main

sys.exit(main())

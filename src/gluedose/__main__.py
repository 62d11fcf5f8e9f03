"""``python -m gluedose``."""

import sys

from gluedose.cli.__main__ import main

sys.exit(main())

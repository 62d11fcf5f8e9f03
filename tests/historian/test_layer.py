"""The historian is a low layer: importing it loads none of the layers above it, and no
database driver (psycopg only when a PostgreSQL URL is opened)."""

import subprocess
import sys


def test_importing_the_historian_loads_no_upper_layer_and_no_driver():
    code = ("import sys, gluedose.historian, gluedose.historian._sqlite; "
            "print(' '.join(sorted(m for m in sys.modules if m.startswith(('gluedose.', "
            "'psycopg', 'asyncua', 'pymodbus', 'scipy', 'numba')))))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.split()
    allowed = ("gluedose.historian", "gluedose.errors", "gluedose._tables", "gluedose._io",
               "gluedose._validation")
    assert out
    assert [m for m in out if not m.startswith(allowed)] == []

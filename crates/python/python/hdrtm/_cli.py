"""The ``hdrtm`` command installed with the wheel.

It is the Rust binary's command line itself (``hdrtm_cli::run``, called by the extension), so
its options, messages, exit statuses and output bytes are the binary's.
"""

import sys

from ._hdrtm import _run_cli


def main() -> None:
    """Runs ``hdrtm`` on ``sys.argv`` and exits with its status."""
    sys.exit(_run_cli(["hdrtm", *sys.argv[1:]]))

"""``python -m qpsteer.native``: build (if needed) and load the native kernel, and say which path runs.

Exit status 0 when the kernel is loaded, 1 when the batched laws will use numpy (the reason is
printed). Run it once on each machine of a cluster, or in an image build, to have the kernel
compiled before the first sweep.
"""

from __future__ import annotations

import argparse
import sys

from qpsteer import native

DESCRIPTION = (
    "Build (if needed) and load the native kernel of the batched laws, and say which path they run: "
    "exit 0 with the kernel, 1 with numpy."
)


def main(argv: list[str] | None = None) -> int:
    """Print :func:`qpsteer.native.status` and the cache folder; 0 if the kernel is loaded, else 1."""
    parser = argparse.ArgumentParser(prog="python -m qpsteer.native", description=DESCRIPTION)
    parser.parse_args(argv)
    print(native.status())
    print(f"cache: {native.cache_dir()}")
    return 0 if native.available() else 1


if __name__ == "__main__":
    sys.exit(main())

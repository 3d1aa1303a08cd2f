#!/usr/bin/env bash
# Installs what bench/compare_vtk.py needs (numpy and VTK 9 for Python), from Debian packages.
# Only the comparison script uses them: the library, the CLI and the tests do not.
# Safe to run twice: apt-get only installs what is missing.
set -euo pipefail
bash "$(dirname "$0")/apt-install.sh" setup-bench python3 python3-numpy python3-vtk9

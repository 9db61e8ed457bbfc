#!/usr/bin/env bash
# Regenerates the C interface's header from runtime-c/ (commit the result; CI checks it).
set -euo pipefail
cd "$(dirname "$0")/../runtime-c"
cbindgen --quiet --config cbindgen.toml --crate egodrive-runtime-c --output include/egodrive.h
echo "wrote runtime-c/include/egodrive.h"

#!/usr/bin/env bash
# Installs what egodrive's builds and tests need on a fresh Debian machine with rustup.
# Idempotent: every step is skipped when its tool is already there.
set -euo pipefail

need_apt=()
command -v qemu-aarch64 >/dev/null || need_apt+=(qemu-user)
command -v aarch64-linux-gnu-gcc >/dev/null || need_apt+=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross)
# PostgreSQL server binaries (initdb, pg_ctl): the multi-machine worker tests start a throwaway
# server on loopback (hpo-host/study/tests/support/pg_server.rs); as root they run it as `postgres`.
compgen -G '/usr/lib/postgresql/*/bin/initdb' >/dev/null || need_apt+=(postgresql)
# The study report's tests: headless Chromium screenshots the HTML report, and a Python venv
# gets statsmodels from PyPI for the ANOVA cross-check (Debian's python3 needs python3-venv).
command -v chromium >/dev/null || need_apt+=(chromium)
python3 -c 'import venv, ensurepip' 2>/dev/null || need_apt+=(python3 python3-venv)
# The C interface (scripts/c-abi.sh): the Cortex-M4F image's compiler and newlib's headers,
# and the board model it runs on.
command -v arm-none-eabi-gcc >/dev/null || need_apt+=(gcc-arm-none-eabi libnewlib-arm-none-eabi)
command -v qemu-system-arm >/dev/null || need_apt+=(qemu-system-arm)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: apt-get install ${need_apt[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# statsmodels + pandas for hpo-host/tests/report_statsmodels.rs (found there via target/pyenv).
pyenv="$(cd "$(dirname "$0")/.." && pwd)/target/pyenv"
if ! "$pyenv/bin/python" -c 'import statsmodels, pandas' 2>/dev/null; then
  echo "setup: pip install statsmodels pandas into $pyenv"
  python3 -m venv "$pyenv"
  "$pyenv/bin/pip" install -q statsmodels pandas
fi

# The iceoryx2 Python bindings for tests/tests/hil.rs's Python HIL client (issue #7).
if ! "$pyenv/bin/python" -c 'import iceoryx2' 2>/dev/null; then
  echo "setup: pip install iceoryx2 into $pyenv"
  [ -x "$pyenv/bin/pip" ] || python3 -m venv "$pyenv"
  "$pyenv/bin/pip" install -q 'iceoryx2==0.10.*'
fi

installed=$(rustup target list --installed)
for t in thumbv7em-none-eabihf aarch64-unknown-linux-gnu; do
  grep -qx "$t" <<<"$installed" || rustup target add "$t"
done
rustup component list --installed | grep -q '^clippy' || rustup component add clippy rustfmt

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --quiet
# The C header's generator (runtime-c/cbindgen.toml); CI checks the committed header with it,
# so the version is pinned (another version may word the same header differently).
[ "$(cbindgen --version 2>/dev/null)" = "cbindgen 0.29.4" ] || cargo install cbindgen --version 0.29.4 --locked --quiet --force

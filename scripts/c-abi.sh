#!/usr/bin/env bash
# The runtime's C interface (runtime-c/), checked end to end; scripts/test.sh runs it.
#   1. the committed header is what cbindgen generates (a stale header fails);
#   2. the host C harness (gcc, AddressSanitizer + UndefinedBehaviorSanitizer) passes its
#      bad-input checks and prints the golden hashes of the Rust golden test;
#   3. a bare-metal Cortex-M4F image (thumbv7em staticlib + arm-none-eabi-gcc, our own
#      start-up and linker script) prints the same hashes under qemu-system-arm (mps2-an386),
#      and links only while no panic is reachable;
#   each comparison has a negative control that shows it can fail.
# Needs cbindgen, gcc, arm-none-eabi-gcc and qemu-system-arm (scripts/setup.sh installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
expected=runtime-c/tests/fixtures/golden-small.hashes
weights=runtime/tests/fixtures/golden-small.policy
cases=runtime-c/tests/fixtures/golden-small.cases

# Compares the "hash …" lines of a run's output with a file of expected hashes.
same_hashes() { diff <(sed -n 's/^hash //p' "$1") "$2" >/dev/null; }
# A copy of the expected hashes with one digit of the first changed: the negative control.
tampered() { sed '1s/.$/x/' "$expected" >"$work/tampered.hashes"; echo "$work/tampered.hashes"; }

echo "-- header: runtime-c/include/egodrive.h is what cbindgen generates"
(cd runtime-c && cbindgen --quiet --config cbindgen.toml --crate egodrive-runtime-c --output "$work/egodrive.h")
if ! cmp -s "$work/egodrive.h" runtime-c/include/egodrive.h; then
  diff -u runtime-c/include/egodrive.h "$work/egodrive.h" | head -40 >&2 || true
  echo "runtime-c/include/egodrive.h is stale: run scripts/c-header.sh and commit it" >&2
  exit 1
fi
printf '/* a stale line */\n' >>"$work/egodrive.h"
if cmp -s "$work/egodrive.h" runtime-c/include/egodrive.h; then
  echo "negative control failed: a changed header compared equal" >&2
  exit 1
fi
echo "header up to date; negative control: a changed header is caught"

echo "-- host C harness (gcc -fsanitize=address,undefined)"
cargo build -q -p egodrive-runtime-c
native_libs="-lgcc_s -lutil -lrt -lpthread -lm -ldl -lc"
gcc -std=c11 -Wall -Wextra -Werror -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
  -Iruntime-c/include -Iruntime-c/c runtime-c/c/host_harness.c "$target_dir/debug/libegodrive_runtime_c.a" \
  $native_libs -o "$work/host_harness"
"$work/host_harness" bad-input "$weights" >"$work/bad-input.txt" || { cat "$work/bad-input.txt" >&2; exit 1; }
tail -n 1 "$work/bad-input.txt"
"$work/host_harness" golden "$weights" "$cases" | tee "$work/host.txt"
same_hashes "$work/host.txt" "$expected" || { echo "host C harness: hashes differ from $expected" >&2; exit 1; }
if same_hashes "$work/host.txt" "$(tampered)"; then
  echo "negative control failed: a changed hash compared equal" >&2
  exit 1
fi
echo "host hashes equal the Rust golden test's; negative control: a changed hash is caught"

echo "-- Cortex-M4F image under qemu-system-arm (mps2-an386)"
arm_flags=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2 -std=c11 -Wall -Wextra -Werror
  -ffreestanding -ffunction-sections -fdata-sections -Iruntime-c/include -Iruntime-c/c -Iruntime-c/c/cortex-m
  -Wa,-I,runtime/tests/fixtures -Wa,-I,runtime-c/tests/fixtures)
m4_sources=(runtime-c/c/cortex-m/startup.c runtime-c/c/cortex-m/main.c runtime-c/c/cortex-m/fixtures.S)
link_m4() { # $1: staticlib, $2: output
  arm-none-eabi-gcc "${arm_flags[@]}" "${m4_sources[@]}" "$1" -nostdlib -nostartfiles -Wl,--gc-sections \
    -Wl,-T,runtime-c/c/cortex-m/link.ld -Wl,-z,noexecstack -lgcc -o "$2"
}
cargo rustc -q -p egodrive-runtime-c --profile ecu --target thumbv7em-none-eabihf --crate-type staticlib
staticlib="$target_dir/thumbv7em-none-eabihf/ecu/libegodrive_runtime_c.a"
link_m4 "$staticlib" "$work/golden-m4.elf"
arm-none-eabi-size "$work/golden-m4.elf"
timeout 120 qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -kernel "$work/golden-m4.elf" 2>&1 | tee "$work/m4.txt"
# (QEMU writes semihosting output to its stderr.)
same_hashes "$work/m4.txt" "$expected" || { echo "Cortex-M4F: hashes differ from $expected" >&2; exit 1; }
if same_hashes "$work/m4.txt" "$(tampered)"; then
  echo "negative control failed: a changed hash compared equal" >&2
  exit 1
fi
echo "Cortex-M4F hashes equal the Rust golden test's; negative control: a changed hash is caught"
cp "$staticlib" "$work/ok.a"
cargo rustc -q -p egodrive-runtime-c --profile ecu --target thumbv7em-none-eabihf --crate-type staticlib \
  --features panic-canary
if link_m4 "$staticlib" "$work/canary.elf" 2>/dev/null; then
  echo "the panic check is vacuous: the canary's reachable panic linked" >&2
  exit 1
fi
echo "negative control: the canary's reachable panic fails the Cortex-M4F link, as it must"

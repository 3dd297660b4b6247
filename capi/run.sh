#!/usr/bin/env bash
# The C API's checks (capi/README.md): the header is current, the host
# tests, and the C example built with arm-none-eabi-gcc against the
# cross-built staticlib, run on QEMU mps2-an386 against the host's digests.
#
# usage: capi/run.sh [step...]
# steps (default: all, in this order):
#   header    regenerate include/interaug.h with cbindgen into target/ and
#             diff it with the checked-in one: fails when it is stale
#   snippet   copy capi/examples/c/snippet.c into capi/README.md (not in the default list)
#   cheader   the header compiles as C99 and C++ with -Wall -Wextra -Werror (host gcc/g++)
#   test      cargo test -p interaug-capi (host: the C functions from Rust)
#   prepare   both blobs and their golden cases from firmware/run.sh prepare
#             (host: the digests come from the runtime at run time, never
#             from a file in git; exported again only when their inputs changed)
#   lib       the staticlib for thumbv7em-none-eabihf, with the no-panic link check
#   c         the C example linked against it (every exported function kept
#             with -u, --gc-sections), and the canary that must fail to link
#   qemu      the C example on mps2-an386: every case's digest equals the host's
#   negative  a cases file with one flipped digest bit: the example must exit 1
#   size      code and data of the C example, the library's share
# Needs: cbindgen (cargo install cbindgen --locked), Debian's rustc-web
# rust-web-src cargo-web, gcc-arm-none-eabi, qemu-system-arm (.ci/run
# capi installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=never

host_cargo=$(command -v cargo || echo "$HOME/.cargo/bin/cargo")
out=target/capi
golden=$out/golden
lib_dir=target/thumbv7em-capi/thumbv7em-none-eabihf/release
ex=capi/examples/c
# cmu25-paper cases on QEMU: the shortest-template case of each task.
PAPER_PER_TASK=${INTERAUG_PAPER_PER_TASK:-1}
QEMU_TIMEOUT=${INTERAUG_QEMU_TIMEOUT:-900}

CFLAGS=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2 -std=c11
    -Wall -Wextra -Werror -ffreestanding -ffunction-sections -fdata-sections -Icapi/include)
LDFLAGS=(-nostartfiles -Wl,-z,noexecstack -T "$ex/mps2-an386.ld" -Wl,--gc-sections --specs=nano.specs --specs=nosys.specs)

step_header() {
    mkdir -p "$out"
    cbindgen --quiet --config capi/cbindgen.toml --crate interaug-capi --output "$out/interaug.h"
    if ! diff -u capi/include/interaug.h "$out/interaug.h"; then
        echo "capi/include/interaug.h is stale: regenerate it with" >&2
        echo "  cbindgen --config capi/cbindgen.toml --crate interaug-capi --output capi/include/interaug.h" >&2
        return 1
    fi
    echo "header: capi/include/interaug.h is what cbindgen generates from capi/src"
    readme_snippet check
}

# capi/README.md's C block between the snippet markers is
# capi/examples/c/snippet.c: `check` fails when they differ, `write` copies it.
readme_snippet() {
    python3 - "$1" <<'PY'
import re, sys
readme, src = "capi/README.md", "capi/examples/c/snippet.c"
text, code = open(readme).read(), open(src).read()
pat = re.compile(r"(<!-- snippet: capi/examples/c/snippet.c -->\n```c\n)(.*?)(```\n<!-- end snippet -->)", re.S)
m = pat.search(text)
if not m:
    sys.exit(f"{readme}: no snippet markers")
if sys.argv[1] == "write":
    open(readme, "w").write(text[: m.start(2)] + code + text[m.end(2) :])
elif m.group(2) != code:
    sys.exit(f"{readme}: the snippet differs from {src}: run capi/run.sh snippet")
print(f"header: the README's snippet is {src}")
PY
}
step_snippet() { readme_snippet write; }

step_cheader() {
    mkdir -p "$out"
    printf '#include "interaug.h"\nint main(void) { return interaug_workspace_bytes() == INTERAUG_WORKSPACE_BYTES ? 0 : 1; }\n' >"$out/hdr.c"
    gcc -std=c99 -pedantic -Wall -Wextra -Werror -Icapi/include -c "$out/hdr.c" -o "$out/hdr.o"
    cp "$out/hdr.c" "$out/hdr.cpp"
    if command -v g++ >/dev/null; then
        g++ -std=c++11 -Wall -Wextra -Werror -Icapi/include -c "$out/hdr.cpp" -o "$out/hdrpp.o"
    fi
    arm-none-eabi-gcc "${CFLAGS[@]}" -std=c99 -pedantic -c "$out/hdr.c" -o "$out/hdr-arm.o"
    echo "cheader: the header compiles as C99 (host and arm-none-eabi) and C++11"
}

step_test() { "$host_cargo" test -p interaug-capi --release; }

# The blobs and cases are firmware/run.sh prepare's (the same export and
# golden cases, with its cache: written again only when the host binaries,
# the fixtures or the case limit changed), copied here so that this script
# never runs against files another step is rewriting.
step_prepare() {
    firmware/run.sh prepare
    mkdir -p "$golden"
    local f
    for f in cmu25-small.postcard cmu25-small.cases cmu25-paper.postcard cmu25-paper.cases; do
        cp "firmware/golden/$f" "$golden/$f"
    done
}

# The staticlib as a C build links it: fat LTO, one codegen unit, abort on
# panic (the firmware's release profile), core built from source.
cross_lib() {
    env RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR=target/thumbv7em-capi \
        CARGO_PROFILE_RELEASE_LTO=fat CARGO_PROFILE_RELEASE_CODEGEN_UNITS=1 \
        CARGO_PROFILE_RELEASE_PANIC=abort \
        /usr/bin/cargo build -Zbuild-std=core --target thumbv7em-none-eabihf \
        -p interaug-capi --release "$@"
}

step_lib() {
    mkdir -p "$out"
    cross_lib --features link-check-canary
    cp "$lib_dir/libinteraug_capi.a" "$out/libinteraug_capi-canary.a"
    cross_lib --features link-check
    cp "$lib_dir/libinteraug_capi.a" "$out/libinteraug_capi.a"
}

# -u for every function the header declares: each is a root of the link,
# so --gc-sections keeps all of them and the link check covers the API.
keep_api() {
    grep -oE '\binteraug_[a-z_0-9]+\(' capi/include/interaug.h | tr -d '(' | sort -u |
        grep -v '^interaug_canary$' | sed 's/^/-Wl,-u,/'
}

link_example() { # <staticlib> <golden dir> <elf> [extra flags]
    local lib=$1 dir=$2 elf=$3
    shift 3
    arm-none-eabi-gcc "${CFLAGS[@]}" -Wa,-I,"$dir" "${LDFLAGS[@]}" $(keep_api) "$@" \
        "$ex/main.c" "$ex/snippet.c" "$ex/board_mps2.c" "$ex/golden.S" "$lib" -o "$elf"
}

step_c() {
    link_example "$out/libinteraug_capi.a" "$golden" "$out/golden-c.elf" -Wl,-Map,"$out/golden-c.map"
    echo "c: $out/golden-c.elf linked with the link-check library: no exported function can reach a panic"
    # No libc needed: the same link without newlib and libgcc.
    arm-none-eabi-gcc "${CFLAGS[@]}" -Wa,-I,"$golden" -nostdlib -T "$ex/mps2-an386.ld" -Wl,--gc-sections \
        -Wl,-z,noexecstack $(keep_api) "$ex/main.c" "$ex/snippet.c" "$ex/board_mps2.c" "$ex/golden.S" \
        "$out/libinteraug_capi.a" -o "$out/golden-c-nolibc.elf"
    echo "c: the example also links with -nostdlib (the library needs no libc)"
    if link_example "$out/libinteraug_capi-canary.a" "$golden" "$out/canary.elf" -Wl,-u,interaug_canary \
        >"$out/canary.log" 2>&1; then
        echo "c: the canary linked, so the check cannot see panic paths" >&2
        return 1
    fi
    if ! grep -q interaug_panic_path_is_reachable "$out/canary.log"; then
        echo "c: the canary failed to link for another reason:" >&2
        tail -20 "$out/canary.log" >&2
        return 1
    fi
    echo "c: the canary (one out-of-bounds index) fails to link, as it must"
}

qemu() { # <elf>
    timeout "$QEMU_TIMEOUT" qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none \
        -serial none -semihosting-config enable=on,target=native -kernel "$1"
}

step_qemu() { qemu "$out/golden-c.elf"; }

step_negative() {
    local d=$out/golden-tampered rc=0
    mkdir -p "$d"
    cp "$golden"/*.postcard "$golden/cmu25-paper.cases" "$d/"
    target/release/examples/golden_cases fixtures/cmu25-small "$golden/cmu25-small.postcard" "$d/cmu25-small.cases" 1
    python3 - "$d/cmu25-small.cases" <<'PY'
import sys
p = sys.argv[1]
b = bytearray(open(p, "rb").read())
b[-1] ^= 0x01   # the last byte of the last case's digest
open(p, "wb").write(b)
PY
    link_example "$out/libinteraug_capi.a" "$d" "$out/golden-c-tampered.elf"
    qemu "$out/golden-c-tampered.elf" || rc=$?
    if [ "$rc" -ne 1 ]; then
        echo "negative control: expected exit 1 for a wrong digest, got $rc" >&2
        return 1
    fi
    echo "negative control: a wrong digest fails the C example (exit 1), as it must"
}

step_size() {
    arm-none-eabi-size -A "$out/golden-c.elf" | grep -E '^(section|\.text|\.rodata|\.data|\.bss)'
    # The library's code in the ELF: the .text of the archive's members,
    # from the link map (the Rust code, core and compiler_builtins).
    python3 - "$out/golden-c.map" <<'PY'
import re, sys
text = 0
# Only what was linked (the map lists the discarded input sections first).
linked = open(sys.argv[1]).read().split("Linker script and memory map", 1)[-1]
for m in re.finditer(r"^ \.text\S*\s*\n?\s+0x[0-9a-f]+\s+0x([0-9a-f]+)\s+(\S+)", linked, re.M):
    if "libinteraug_capi.a" in m.group(2):
        text += int(m.group(1), 16)
print(f"library code linked into the C example: {text} bytes of .text")
PY
}

steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(header cheader test prepare lib c qemu negative size)
for s in "${steps[@]}"; do
    echo "=== capi/run.sh: $s ==="
    start=$(date +%s)
    "step_$s"
    echo "=== capi/run.sh: $s ok ($(( $(date +%s) - start )) s) ==="
done

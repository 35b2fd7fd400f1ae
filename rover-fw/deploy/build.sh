#!/usr/bin/env bash
# Builds static rover-fw binaries for the rover's PC/104 computers: x86_64 and
# i686 (the 933 MHz class boards), both against musl so they run on any Linux
# with no libraries installed. Links with the toolchain's own lld (rust-lld)
# and musl's self-contained start files, so no C cross toolchain is needed.
#
#   rover-fw/deploy/build.sh            # both targets
#   rover-fw/deploy/build.sh i686-unknown-linux-musl
#
# The binaries land in target/<triple>/release/rover-fw; the script prints their
# size. The V4L2 camera backend is built in (--features v4l2).
set -euo pipefail
cd "$(dirname "$0")/../.."

targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then
    targets=(x86_64-unknown-linux-musl i686-unknown-linux-musl)
fi

for target in "${targets[@]}"; do
    rustup target add "$target" >/dev/null
done

for target in "${targets[@]}"; do
    echo "==> rover-fw for $target"
    # rust-lld with the ld.lld flavour links musl's self-contained crt objects
    # that rustup ships with the target.
    env "CARGO_TARGET_$(echo "$target" | tr 'a-z-' 'A-Z_')_LINKER=rust-lld" \
        "CARGO_TARGET_$(echo "$target" | tr 'a-z-' 'A-Z_')_RUSTFLAGS=-C linker-flavor=ld.lld -C target-feature=+crt-static" \
        cargo build --release --locked -p rover-fw --bin rover-fw --features v4l2 --target "$target"
    binary="target/$target/release/rover-fw"
    if command -v file >/dev/null; then
        file "$binary"
    fi
    printf '%s: %s bytes\n' "$binary" "$(stat -c %s "$binary")"
done

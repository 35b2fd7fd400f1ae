#!/usr/bin/env bash
# Smoke run of every fuzz target, for CI: each target of this crate and of
# protocol/fuzz runs for FUZZ_SECONDS (default 5) from its checked-in seeds, with a
# scratch corpus; the first crash fails the run and leaves its input under
# <crate>/artifacts/<target>/.
#
#   bash fuzz/smoke.sh            # every target, 5 s each
#   FUZZ_SECONDS=600 bash fuzz/smoke.sh mission   # one target, longer
#
# cargo-fuzz is installed when missing. libFuzzer needs -Zsanitizer, a nightly flag:
# RUSTC_BOOTSTRAP=1 lets the stable toolchain take it.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
seconds="${FUZZ_SECONDS:-5}"
export RUSTC_BOOTSTRAP=1

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz smoke: installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

# crate directory, target, seed folder (empty: none)
targets=(
    "$here scenario_toml $here/seeds/scenario_toml"
    "$here scenario_json $here/seeds/scenario_json"
    "$here mission $here/seeds/mission"
    "$here rover_config $here/seeds/rover_config"
    "$here world $here/seeds/world"
    "$here gx1_stream $here/seeds/gx1_stream"
    "$here sv203_reply $here/seeds/sv203_reply"
    "$root/protocol/fuzz frame_decoder -"
    "$root/protocol/fuzz text_decoder -"
    "$root/protocol/fuzz verifier -"
)

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT

ran=0
for entry in "${targets[@]}"; do
    read -r dir target seeds <<<"$entry"
    if [ "$#" -gt 0 ] && [[ " $* " != *" $target "* ]]; then
        continue
    fi
    corpus=("$scratch/$target")
    mkdir -p "${corpus[0]}"
    if [ "$seeds" != "-" ]; then
        corpus+=("$seeds")
    fi
    echo "fuzz smoke: $target for ${seconds} s"
    log="$scratch/$target.log"
    if ! (cd "$dir" && cargo fuzz run "$target" "${corpus[@]}" -- \
        -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 -print_final_stats=1) \
        >"$log" 2>&1; then
        tail -n 60 "$log"
        echo "fuzz smoke: $target FAILED (input under $dir/artifacts/$target/)"
        exit 1
    fi
    grep -E '^(Done [0-9]+ runs|stat::number_of_executed_units|stat::average_exec_per_sec)' "$log" || true
    ran=$((ran + 1))
done
echo "fuzz-smoke: $ran passed, 0 failed"

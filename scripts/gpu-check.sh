#!/usr/bin/env bash
# scripts/gpu-check.sh: the prepared check of the GPU path on a machine with a data-centre GPU
# (an NVIDIA H100, say) that has no Rust toolchain and no network. It is handed a prebuilt
# release binary and the prebuilt test binary (`it`, built with CI=1), and in under 7 minutes
# (every step under `timeout`, all of them under one overall budget):
#   1. the machine: cores, kernel, nvidia-smi, vulkaninfo, the Vulkan loader (installs a
#      libvulkan1_*.deb carried beside the script or in the current folder when it is missing);
#   2. the adapter line: a short `bench --only gpu` names the adapter wgpu took;
#   3. the GPU tests: each `gpu_*` module of the test binary (`it`), with CI=1 (a missing
#      adapter fails them; an ignored test is a failure too), pass/fail each;
#   4. `bench --only gpu` (JSON in OUT/bench-gpu.json);
#   5. whole `rpm` runs on a synthetic sequence at three `--batch-events` sizes beside one CPU
#      run, timed, jobs' events taken on the device (`--gpu-take device`), plus one at the middle
#      size taken on the host (`--gpu-take host`), each GPU CSV compared byte for byte with the
#      CPU CSV.
# Then a summary; the exit status is 0 only if every step passed (2: bad arguments).
#
# Usage: scripts/gpu-check.sh [--bin PATH_TO_rotorcast] [--tests DIR_WITH_THE_TEST_BINARY]
#                             [--out DIR] [--quick] [--work DIR] [--budget SECONDS]
# OUT receives at most seven files (gpu-check.log, bench-gpu.json, rpm-cpu.csv, rpm-gpu-*.csv),
# small enough to come back from a device machine; the synthetic sequence (over 100 MB for
# 16 s) and the per-command captures go to the work folder (default: a temporary folder,
# removed at the end; one given with --work is kept).
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: scripts/gpu-check.sh [--bin PATH_TO_rotorcast] [--tests DIR_WITH_THE_TEST_BINARY]
                            [--out DIR] [--quick] [--work DIR] [--budget SECONDS]
  --bin PATH      the release binary (default target/release/rotorcast)
  --tests DIR     folder holding the prebuilt test binary it-* (the newest is run; its
                  gpu_* modules, one at a time) (default target/release/deps)
  --out DIR       log, bench JSON and RPM CSVs (default gpu-check-out)
  --quick         small sizes (a 2 s sequence, 0.5 s benches, batches 262144 1048576 4194304)
  --work DIR      scratch folder for the synthetic sequence (default: a temporary one, removed)
  --budget S      overall time limit in seconds (default 400; every step's timeout fits in it)
Exit status: 0 every step passed; 1 some step failed; 2 bad arguments.
EOF
}

ARGS=("$@")
BIN=target/release/rotorcast
TESTS=target/release/deps
OUT=gpu-check-out
QUICK=0
WORK=
BUDGET=400

need_value() {
    if [[ $# -lt 2 || -z $2 ]]; then
        echo "gpu-check: $1 needs a value" >&2
        usage >&2
        exit 2
    fi
}

while [[ $# -gt 0 ]]; do
    case $1 in
        --bin) need_value "$@"; BIN=$2; shift 2 ;;
        --tests) need_value "$@"; TESTS=$2; shift 2 ;;
        --out) need_value "$@"; OUT=$2; shift 2 ;;
        --work) need_value "$@"; WORK=$2; shift 2 ;;
        --budget) need_value "$@"; BUDGET=$2; shift 2 ;;
        --quick) QUICK=1; shift ;;
        -h | --help) usage; exit 0 ;;
        *) echo "gpu-check: unknown argument: $1" >&2; usage >&2; exit 2 ;;
    esac
done
if ! [[ $BUDGET =~ ^[0-9]+$ ]] || [[ $BUDGET -lt 30 ]]; then
    echo "gpu-check: --budget $BUDGET: expected whole seconds, at least 30" >&2
    exit 2
fi

# Everything below also goes to OUT/gpu-check.log: the script runs itself once more with its
# output through tee, so the log is complete when the script returns.
if [[ -z ${GPU_CHECK_LOGGING:-} ]]; then
    mkdir -p "$OUT"
    set +e
    GPU_CHECK_LOGGING=1 bash "${BASH_SOURCE[0]}" "${ARGS[@]}" 2>&1 | tee "$OUT/gpu-check.log"
    rc=${PIPESTATUS[0]}
    exit "$rc"
fi

START=$(date +%s)
SCRIPT_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO_ROOT=$(cd "$SCRIPT_DIR/.." && pwd)
OUT=$(cd "$OUT" && pwd)
if [[ -z $WORK ]]; then
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check-work.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
else
    mkdir -p "$WORK"
    WORK=$(cd "$WORK" && pwd)
fi
rm -f "$OUT/bench-gpu.json" "$OUT"/rpm-cpu.csv "$OUT"/rpm-gpu-*.csv

if [[ $QUICK -eq 1 ]]; then
    # Smaller still than a 1 s bench and a 4 s sequence: the quick run is what the test suite
    # runs on lavapipe (tests/it/gpu_check_script.rs), on a 2-core machine, in about a minute.
    MODE=quick
    ADAPTER_SECONDS=0.5
    BENCH_SECONDS=0.5
    BENCH_REPEATS=1
    SYNTH_DURATION=2
    BATCHES=(262144 1048576 4194304)
else
    MODE=full
    ADAPTER_SECONDS=1
    BENCH_SECONDS=4
    BENCH_REPEATS=3
    SYNTH_DURATION=16
    BATCHES=(1048576 8388608 33554432)
fi

FAILS=()
fail() {
    FAILS+=("$*")
    echo "FAIL: $*"
}

step() {
    echo
    echo "==== gpu-check step $1: $2 ($(elapsed) s elapsed of $BUDGET) ===="
}

elapsed() { echo $(($(date +%s) - START)); }

# limit CAP [RESERVE]: the timeout for a command, CAP seconds at most, leaving RESERVE seconds
# of the budget (and 5 for the summary) to the steps after it. 0 when nothing is left.
limit() {
    local cap=$1 reserve=${2:-0} left
    left=$((BUDGET - $(elapsed) - reserve - 5))
    if [[ $left -lt 0 ]]; then left=0; fi
    if [[ $left -lt $cap ]]; then echo "$left"; else echo "$cap"; fi
}

# guarded CAP RESERVE WHAT CMD...: CMD under `timeout`; its status is returned, a timeout or no
# time left said on a line of its own.
guarded() {
    local cap=$1 reserve=$2 what=$3 t rc=0
    shift 3
    t=$(limit "$cap" "$reserve")
    if [[ $t -lt 5 ]]; then
        echo "gpu-check: no time left in the ${BUDGET} s budget for $what"
        return 124
    fi
    timeout -k 10 "$t" "$@" || rc=$?
    if [[ $rc -eq 124 || $rc -eq 137 ]]; then
        echo "gpu-check: $what timed out after $t s"
    fi
    return "$rc"
}

secs_between() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }

echo "gpu-check: $(date -u '+%Y-%m-%d %H:%M:%S UTC'), $MODE mode, budget $BUDGET s"
echo "gpu-check: bin $BIN, tests $TESTS, out $OUT, work $WORK"
if [[ ! -x $BIN || -d $BIN ]]; then
    echo "gpu-check: --bin $BIN: not an executable file"
    exit 2
fi
BIN=$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")
if [[ -d $TESTS ]]; then
    TESTS=$(cd "$TESTS" && pwd)
fi

# ---------------------------------------------------------------------------------------------
step 1 "the machine"
echo "nproc: $(nproc)"
echo "uname: $(uname -a)"
CARD="none (no nvidia-smi)"
if command -v nvidia-smi >/dev/null 2>&1; then
    if smi=$(timeout 30 nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>&1); then
        echo "$smi"
        CARD=$(printf '%s\n' "$smi" | sed -n 2p)
    else
        echo "note: nvidia-smi failed: $smi"
        CARD="unknown (nvidia-smi failed)"
    fi
else
    echo "note: nvidia-smi not found: skipped"
fi
if command -v vulkaninfo >/dev/null 2>&1; then
    timeout 30 vulkaninfo --summary 2>&1 || echo "note: vulkaninfo --summary failed (status $?)"
else
    echo "note: vulkaninfo not found: skipped"
fi

find_loader() {
    local cache dir
    cache=$(ldconfig -p 2>/dev/null || true)
    if grep -Eq '^[[:space:]]*libvulkan\.so\.1[[:space:]]' <<<"$cache"; then
        grep -E '^[[:space:]]*libvulkan\.so\.1[[:space:]]' <<<"$cache" | head -1 | sed 's/^[[:space:]]*/ldconfig: /'
        return 0
    fi
    local dirs=(/lib/x86_64-linux-gnu /usr/lib/x86_64-linux-gnu /lib64 /usr/lib64 /lib /usr/lib
        /usr/local/lib /usr/local/lib64 /usr/local/nvidia/lib64 /usr/local/nvidia/lib)
    local extra
    IFS=: read -r -a extra <<<"${LD_LIBRARY_PATH:-}"
    for dir in "${extra[@]}" "${dirs[@]}"; do
        if [[ -n $dir && -e $dir/libvulkan.so.1 ]]; then
            echo "found: $dir/libvulkan.so.1"
            return 0
        fi
    done
    return 1
}

if where=$(find_loader); then
    echo "vulkan loader: $where"
else
    echo "NOTE: no Vulkan loader (libvulkan.so.1) on this machine: wgpu finds no adapter without it."
    echo "NOTE: install it, e.g. carry libvulkan1_*.deb beside this script and run dpkg -i libvulkan1_*.deb as root."
    shopt -s nullglob
    debs=("$SCRIPT_DIR"/libvulkan1_*.deb ./libvulkan1_*.deb)
    shopt -u nullglob
    if [[ ${#debs[@]} -eq 0 ]]; then
        echo "note: no libvulkan1_*.deb in $SCRIPT_DIR or $(pwd)"
    elif [[ $(id -u) -ne 0 ]]; then
        echo "note: ${debs[0]} is here, but installing it needs root"
    elif ! command -v dpkg >/dev/null 2>&1; then
        echo "note: ${debs[0]} is here, but there is no dpkg"
    else
        echo "installing ${debs[0]}"
        if ! timeout 60 dpkg -i "${debs[0]}"; then
            echo "note: dpkg -i failed; unpacking it with dpkg -x instead"
            timeout 60 dpkg -x "${debs[0]}" / || true
        fi
        ldconfig || true
        if where=$(find_loader); then
            echo "vulkan loader: $where"
        else
            echo "NOTE: still no Vulkan loader after installing ${debs[0]}"
        fi
    fi
fi

# Vulkan drivers (ICDs) the loader can see; an NVIDIA machine whose driver manifest lies outside
# the usual folders gets VK_DRIVER_FILES pointed at it.
shopt -s nullglob
icds=(/usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json /usr/local/share/vulkan/icd.d/*.json)
shopt -u nullglob
echo "vulkan drivers (icd.d): ${icds[*]:-none}"
nv_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [[ -z ${VK_DRIVER_FILES:-}${VK_ICD_FILENAMES:-} ]] && command -v nvidia-smi >/dev/null 2>&1 \
    && [[ " ${icds[*]} " != *nvidia* && -f $nv_icd ]]; then
    export VK_DRIVER_FILES=$nv_icd
    echo "note: no NVIDIA driver manifest in icd.d; using VK_DRIVER_FILES=$VK_DRIVER_FILES"
fi
for var in VK_DRIVER_FILES VK_ICD_FILENAMES WGPU_BACKEND WGPU_ADAPTER_NAME; do
    if [[ -n ${!var:-} ]]; then echo "$var=${!var}"; fi
done

# ---------------------------------------------------------------------------------------------
step 2 "the adapter line"
ADAPTER="none"
rc=0
guarded 120 0 "the adapter bench" "$BIN" --backend gpu bench --only gpu --rpm-seconds "$ADAPTER_SECONDS" \
    --repeats 1 >"$WORK/adapter.stdout" 2>"$WORK/adapter.stderr" || rc=$?
grep -E '^(bench|rpm):' "$WORK/adapter.stderr" || true
if [[ $rc -ne 0 ]]; then
    grep -vE '^(bench|rpm):' "$WORK/adapter.stderr" | tail -n 20 || true
    fail "step 2: $BIN --backend gpu bench --only gpu exited $rc (no usable GPU adapter?)"
fi
line=$(grep -E '^(bench|rpm):.*adapter: ' "$WORK/adapter.stderr" | head -1 || true)
if [[ -n $line ]]; then
    ADAPTER=${line#*adapter: }
    echo "adapter: $ADAPTER"
    if [[ $CARD != none* && $ADAPTER == *", Cpu)" ]]; then
        fail "step 2: this machine has an NVIDIA GPU ($CARD) but wgpu took a software adapter: the NVIDIA Vulkan driver was not found (see VK_DRIVER_FILES)"
    fi
elif [[ $rc -eq 0 ]]; then
    fail "step 2: the bench named no adapter"
fi

# ---------------------------------------------------------------------------------------------
step 3 "GPU tests (the gpu_* modules of the it test binary in $TESTS, CI=1)"
TESTS_PASSED=()
TESTS_FAILED=()
IT=
if [[ -d $TESTS ]]; then
    shopt -s nullglob
    for f in "$TESTS"/it-*; do
        if [[ $f == *.d || -d $f || ! -f $f || ! -x $f ]]; then continue; fi
        # Several builds of the test binary leave several hashes: the newest is the one to run.
        if [[ -z $IT || $f -nt $IT ]]; then
            if [[ -n $IT ]]; then echo "note: skipping older build $(basename "$IT")"; fi
            IT=$f
        else
            echo "note: skipping older build $(basename "$f")"
        fi
    done
    shopt -u nullglob
else
    echo "note: --tests $TESTS is not a folder"
fi
modules=()
if [[ -z $IT ]]; then
    fail "step 3: no executable it-* test binary in $TESTS"
else
    name=$(basename "$IT")
    # Tests read paths fixed when they were built (the rotorcast binary, shaders/): say so
    # when that folder is absent here.
    if [[ -f $IT.d ]]; then
        built=$(sed -n 's/^# env-dep:CARGO_MANIFEST_DIR=//p' "$IT.d" | head -1)
        if [[ -n $built && ! -d $built ]]; then
            echo "note: $name was built in $built, which is absent here: tests that run the binary or read shaders/ from there fail (link it: ln -s $REPO_ROOT $built)"
        fi
    fi
    # The GPU tests are the test binary's gpu_* modules, one step each; gpu_check_script runs
    # this script (on stand-in binaries), not a GPU test of its own.
    rc=0
    list=$(cd "$REPO_ROOT" && timeout 60 "$IT" --list --format terse 2>&1) || rc=$?
    if [[ $rc -ne 0 ]]; then
        printf '%s\n' "$list" | tail -n 20
        fail "step 3: $name --list exited $rc"
    else
        mapfile -t modules < <(printf '%s\n' "$list" | sed -n 's/^\(gpu_[A-Za-z0-9_]*\)::.*: test$/\1/p' | sort -u | grep -vx gpu_check_script || true)
        echo "test binary: $name; GPU test modules: ${modules[*]:-none}"
        if [[ ${#modules[@]} -eq 0 ]]; then
            fail "step 3: $name has no gpu_* test modules"
        fi
    fi
fi
reserve=$((QUICK == 1 ? 60 : 150))
for m in "${modules[@]}"; do
    echo "--- $m"
    t0=$(date +%s.%N)
    rc=0
    (cd "$REPO_ROOT" && export CI=1 && guarded 240 "$reserve" "$m" "$IT" "$m::") 2>&1 | tee "$WORK/test-$m.out" || rc=$?
    t1=$(date +%s.%N)
    # An ignored test checked nothing: a binary built without CI=1 compiles the GPU tests (or
    # those that read ../shared/fixtures) as ignored where its build machine had no adapter.
    ignored=$(sed -n 's/^test result: .*; \([0-9][0-9]*\) ignored;.*/\1/p' "$WORK/test-$m.out" | tail -n 1)
    if [[ $rc -eq 0 && ${ignored:-0} -gt 0 ]]; then
        TESTS_FAILED+=("$m")
        echo "--- $m: FAIL, $ignored ignored ($(secs_between "$t0" "$t1") s)"
        fail "step 3: $m: $ignored tests ignored, so not checked (build the test binary with CI=1)"
    elif [[ $rc -eq 0 ]]; then
        TESTS_PASSED+=("$m")
        echo "--- $m: PASS ($(secs_between "$t0" "$t1") s)"
    else
        TESTS_FAILED+=("$m")
        echo "--- $m: FAIL, exit $rc ($(secs_between "$t0" "$t1") s)"
        fail "step 3: $m exited $rc"
    fi
done
echo "gpu test modules: ${#TESTS_PASSED[@]} passed, ${#TESTS_FAILED[@]} failed"

# ---------------------------------------------------------------------------------------------
step 4 "bench --only gpu (--rpm-seconds $BENCH_SECONDS --repeats $BENCH_REPEATS)"
rc=0
guarded 180 60 "the bench" "$BIN" --backend gpu bench --only gpu --rpm-seconds "$BENCH_SECONDS" \
    --repeats "$BENCH_REPEATS" --json "$OUT/bench-gpu.json" 2>&1 || rc=$?
if [[ $rc -ne 0 ]]; then
    fail "step 4: bench exited $rc"
elif [[ ! -s $OUT/bench-gpu.json ]]; then
    fail "step 4: bench wrote no $OUT/bench-gpu.json"
else
    echo "bench JSON: $OUT/bench-gpu.json"
fi

# ---------------------------------------------------------------------------------------------
step 5 "whole rpm, GPU at batch sizes ${BATCHES[*]} (and one taking jobs' events on the host) beside the CPU"
SEQ=$WORK/syn/0
RPM_TABLE=()
CSV_NOTE="not compared"
rc=0
rm -rf "$WORK/syn"
guarded 90 30 "synth" "$BIN" synth --out "$WORK/syn" --sequences 1 --duration "$SYNTH_DURATION" 2>&1 || rc=$?
if [[ $rc -ne 0 ]]; then
    fail "step 5: synth exited $rc"
else
    shopt -s nullglob
    event_files=("$SEQ"/Event/events.*)
    shopt -u nullglob
    FILE_EVENTS=
    if [[ ${#event_files[@]} -gt 0 ]]; then
        FILE_EVENTS=$("$BIN" info --json "${event_files[0]}" 2>/dev/null \
            | sed -n 's/^[[:space:]]*"events":[[:space:]]*\([0-9][0-9]*\),\{0,1\}[[:space:]]*$/\1/p' | head -1 || true)
    fi
    echo "sequence: $SEQ, ${FILE_EVENTS:-unknown} events in ${event_files[0]:-no event file}"

    help=$("$BIN" --help 2>&1 || true)
    # GPU rows: "BATCH TAKE", TAKE being who takes the jobs' events (`-`: the binary's default,
    # for a binary without --gpu-take).
    gpu_rows=()
    if [[ $help == *--batch-events* && $help == *--gpu-take* ]]; then
        for n in "${BATCHES[@]}"; do gpu_rows+=("$n device"); done
        gpu_rows+=("${BATCHES[1]} host")
    elif [[ $help == *--batch-events* ]]; then
        echo "note: this binary has no --gpu-take option: its default take at each batch size"
        for n in "${BATCHES[@]}"; do gpu_rows+=("$n -"); done
    else
        echo "note: this binary has no --batch-events option: one GPU row at its default batch size"
        gpu_rows=("default -")
    fi

    # rpm_row BACKEND BATCH TAKE CSV: one timed run (BATCH `-` or `default`: no --batch-events;
    # TAKE `-`: no --gpu-take); appends a table row, returns the run's status.
    rpm_row() {
        local backend=$1 batch=$2 take=$3 csv=$4 t0 t1 secs events rate rc=0 opts=(--backend "$1") err
        err=$WORK/$(basename "$csv" .csv).stderr
        if [[ $batch != - && $batch != default ]]; then opts+=(--batch-events "$batch"); fi
        if [[ $take != - ]]; then opts+=(--gpu-take "$take"); fi
        echo "--- $backend, batch events $batch, take $take: $(basename "$BIN") ${opts[*]} rpm --sequence $SEQ --out $csv"
        t0=$(date +%s.%N)
        guarded 150 10 "rpm $backend $batch" "$BIN" "${opts[@]}" rpm --sequence "$SEQ" --out "$csv" \
            2>"$err" || rc=$?
        t1=$(date +%s.%N)
        cat "$err"
        secs=$(secs_between "$t0" "$t1")
        events=$FILE_EVENTS
        if [[ -z $events ]]; then
            events=$(sed -n 's/^rpm: \([0-9][0-9]*\) events, .*/\1/p' "$err" | head -1)
        fi
        if [[ $rc -ne 0 ]]; then
            RPM_TABLE+=("$(printf '%-8s %14s %7s %10s %14s %12s' "$backend" "$batch" "$take" "$secs" "${events:--}" "FAILED($rc)")")
            return "$rc"
        fi
        rate=$(awk -v n="${events:-0}" -v s="$secs" 'BEGIN { if (s > 0 && n > 0) printf "%.1f", n / s / 1e6; else print "-" }')
        RPM_TABLE+=("$(printf '%-8s %14s %7s %10s %14s %12s' "$backend" "$batch" "$take" "$secs" "${events:--}" "$rate")")
    }

    cpu_ok=1
    rpm_row cpu - - "$OUT/rpm-cpu.csv" || { cpu_ok=0; fail "step 5: the CPU rpm run failed"; }
    gpu_csvs=()
    for row in "${gpu_rows[@]}"; do
        read -r n take <<<"$row"
        csv=$OUT/rpm-gpu-$n.csv
        if [[ $take != - ]]; then csv=$OUT/rpm-gpu-$n-$take.csv; fi
        if rpm_row gpu "$n" "$take" "$csv"; then
            gpu_csvs+=("$csv")
        else
            fail "step 5: the GPU rpm run at batch events $n, take $take failed"
        fi
    done

    echo
    RPM_HEADER=$(printf '%-8s %14s %7s %10s %14s %12s' backend "batch events" take seconds "file events" "M events/s")
    echo "$RPM_HEADER"
    printf '%s\n' "${RPM_TABLE[@]}"

    if [[ $cpu_ok -eq 1 && ${#gpu_csvs[@]} -gt 0 ]]; then
        same=0
        for c in "${gpu_csvs[@]}"; do
            if cmp "$c" "$OUT/rpm-cpu.csv"; then
                same=$((same + 1))
                echo "identical: $(basename "$c") = rpm-cpu.csv"
            else
                fail "step 5: $(basename "$c") DIFFERS from rpm-cpu.csv"
                diff "$OUT/rpm-cpu.csv" "$c" | head -n 10 || true
            fi
        done
        rows=$(($(wc -l <"$OUT/rpm-cpu.csv") - 1))
        if [[ $same -eq ${#gpu_csvs[@]} ]]; then
            CSV_NOTE="the GPU rows equal the CPU rows: all $same GPU CSVs are byte-identical to the CPU CSV ($rows rows)"
        else
            CSV_NOTE="MISMATCH: $((${#gpu_csvs[@]} - same)) of ${#gpu_csvs[@]} GPU CSVs differ from the CPU CSV"
        fi
        echo "$CSV_NOTE"
    fi
fi

# ---------------------------------------------------------------------------------------------
echo
echo "==== gpu-check summary ($MODE mode, $(elapsed) s) ===="
echo "card:      $CARD"
echo "adapter:   $ADAPTER"
echo "tests:     ${#TESTS_PASSED[@]} passed, ${#TESTS_FAILED[@]} failed${TESTS_FAILED[*]:+ (${TESTS_FAILED[*]})}"
if [[ -s $OUT/bench-gpu.json ]]; then
    echo "bench:     $OUT/bench-gpu.json (table in step 4 of $OUT/gpu-check.log)"
else
    echo "bench:     none (step 4 wrote no $OUT/bench-gpu.json)"
fi
echo "rpm:       ${SYNTH_DURATION} s synthetic sequence; GPU CSVs vs CPU: $CSV_NOTE"
if [[ -n ${RPM_HEADER:-} ]]; then
    echo "  $RPM_HEADER"
    for r in "${RPM_TABLE[@]}"; do echo "  $r"; done
fi
if [[ ${#FAILS[@]} -eq 0 ]]; then
    echo "result:    PASS"
    exit 0
fi
echo "result:    FAIL (${#FAILS[@]})"
for f in "${FAILS[@]}"; do echo "  - $f"; done
exit 1

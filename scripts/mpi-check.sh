#!/usr/bin/env bash
# Data-parallel training over MPI, checked bit for bit: 2 ranks x 1 scan x 1 thread on loopback against one
# process with optim.batch_scans = 2, on the tiny preset and a small synthetic dataset. Every tensor of the
# two final checkpoints (weights, batch-norm statistics, optimiser state) must be identical, and so must
# every logged loss. Then a resumed distributed run must equal the uninterrupted one, a rank killed with
# SIGKILL must end the job (no hang) with the last checkpoint intact, a rank stopped with SIGSTOP (hung)
# must be ended by the watchdog (PANOSTER_SYNC_TIMEOUT_S) with a message naming the waiting and the stopped
# rank, and a bad scan on one rank must stop the job with rank 0's message. Prints the throughput of each.
#
# Installs OpenMPI and libclang with apt when missing (as root). Environment: STEPS (default 20),
# WORK (scratch folder, default a temporary one), THREADS_ONE (threads of the one-process run, default 2),
# SKIP_FAULTS=1 to skip the resume, SIGKILL, SIGSTOP and bad-scan checks; CARGO_TARGET_DIR as cargo reads it.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${STEPS:-20}"
threads_one="${THREADS_ONE:-2}"

have_libclang() { ls /usr/lib/llvm-*/lib/libclang*.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1; }
if ! command -v mpirun >/dev/null || ! command -v mpicc >/dev/null || ! have_libclang; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "mpi-check: installing openmpi-bin libopenmpi-dev libclang-dev"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openmpi-bin libopenmpi-dev libclang-dev
  else
    echo "mpi-check: needs mpirun, mpicc and libclang (apt-get install openmpi-bin libopenmpi-dev libclang-dev)" >&2
    exit 1
  fi
fi

cargo build --release --features mpi --bin panoster
work="${WORK:-$(mktemp -d -t panoster-mpi-check.XXXXXX)}"
mkdir -p "$work"
rm -rf "$work/one" "$work/two" "$work/resumed" "$work/killed" "$work/k.rc"
# A copy, so that a later build without the feature does not swap the binary under the runs.
bin="$work/panoster-mpi"
cp "${CARGO_TARGET_DIR:-target}/release/panoster" "$bin"
cat > "$work/config.toml" <<TOML
preset = "tiny"
[run]
validate_every = 0
validate_scans = 2
checkpoint_every = 10
bn_recalibration_scans = 2
[synthetic]
train_scans = 8
valid_scans = 2
TOML
common=(--config "$work/config.toml" --cache "$work/cache" --batch-scans 2 --quiet)
# As root mpirun wants both variables (or --allow-run-as-root); 2 ranks on 2 cores, unbound.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mpi=(mpirun -np 2 --oversubscribe --bind-to none --mca btl self,tcp --mca btl_tcp_if_include lo)

t0=$(date +%s.%N)
"$bin" train "${common[@]}" --steps "$steps" --out "$work/one" --threads "$threads_one" > "$work/one.log" 2>&1 || { cat "$work/one.log"; exit 1; }
t1=$(date +%s.%N)
"${mpi[@]}" "$bin" train "${common[@]}" --steps "$steps" --out "$work/two" --threads 1 > "$work/two.log" 2>&1 || { cat "$work/two.log"; exit 1; }
t2=$(date +%s.%N)

python3 - "$work" "$steps" "$t0" "$t1" "$t2" "$threads_one" <<'PY'
import json, struct, sys
work, steps = sys.argv[1], int(sys.argv[2])
t0, t1, t2 = map(float, sys.argv[3:6])
threads_one = sys.argv[6]

def tensors(path):
    with open(path, "rb") as f:
        data = f.read()
    n = struct.unpack("<Q", data[:8])[0]
    header = json.loads(data[8:8 + n])
    body = data[8 + n:]
    return {k: (v["shape"], body[v["data_offsets"][0]:v["data_offsets"][1]])
            for k, v in header.items() if k != "__metadata__"}

def train_records(path):
    recs = [json.loads(l) for l in open(path) if l.strip()]
    return [r for r in recs if r["kind"] == "train"]

a, b = tensors(f"{work}/one/last.safetensors"), tensors(f"{work}/two/last.safetensors")
if sorted(a) != sorted(b):
    sys.exit(f"mpi-check: FAIL: the checkpoints hold different tensors: {sorted(set(a) ^ set(b))[:5]}")
diff = [k for k in a if a[k] != b[k]]
if diff:
    sys.exit(f"mpi-check: FAIL: {len(diff)} of {len(a)} tensors differ, e.g. {diff[:3]}")
ra, rb = train_records(f"{work}/one/metrics.jsonl"), train_records(f"{work}/two/metrics.jsonl")
strip = lambda rs: [{k: v for k, v in r.items() if k != "seconds"} for r in rs]
if len(ra) != steps or strip(ra) != strip(rb):
    sys.exit(f"mpi-check: FAIL: the logged losses differ ({len(ra)} and {len(rb)} steps)")
scalars = sum(len(v[1]) // 4 for v in a.values())
print(f"mpi-check: OK: {len(a)} tensors ({scalars} scalars, batch-norm statistics and optimiser state "
      f"included) identical bit for bit after {steps} steps, and every logged loss")
for name, recs, wall, what in [("one", ra, t1 - t0, f"1 process x {threads_one} threads, batch_scans 2"),
                               ("two", rb, t2 - t1, "2 ranks x 1 thread, 1 scan each")]:
    step_s = sum(r["seconds"] for r in recs)
    print(f"  {what}: {2 * steps / step_s:.2f} scans/s in the steps ({step_s:.1f} s of steps, "
          f"{wall:.1f} s wall with start-up and validation)")
PY

if [ "${SKIP_FAULTS:-0}" = 1 ]; then exit 0; fi

# Resume: half the steps, then --resume to the end, must equal the uninterrupted distributed run.
half=$((steps / 2))
"${mpi[@]}" "$bin" train "${common[@]}" --out "$work/resumed" --threads 1 --steps "$half" > "$work/r1.log" 2>&1 || { cat "$work/r1.log"; exit 1; }
"${mpi[@]}" "$bin" train --resume --out "$work/resumed" --cache "$work/cache" --steps "$steps" --quiet --threads 1 > "$work/r2.log" 2>&1 || { cat "$work/r2.log"; exit 1; }
python3 - "$work" <<'PY'
import json, struct, sys
work = sys.argv[1]
def tensors(path):
    data = open(path, "rb").read()
    n = struct.unpack("<Q", data[:8])[0]
    header = json.loads(data[8:8 + n])
    return {k: data[8 + n + v["data_offsets"][0]:8 + n + v["data_offsets"][1]] for k, v in header.items() if k != "__metadata__"}
a, b = tensors(f"{work}/two/last.safetensors"), tensors(f"{work}/resumed/last.safetensors")
if a != b:
    sys.exit("mpi-check: FAIL: the resumed distributed run differs from the uninterrupted one")
print("mpi-check: OK: a distributed run resumed half way ends with the same checkpoint, bit for bit")
PY

# The last checkpoint must be whole: its header's tensors end exactly at the end of the file.
check_intact() {
  python3 - "$1" "$2" <<'PY'
import json, struct, sys
data = open(sys.argv[1], "rb").read()
n = struct.unpack("<Q", data[:8])[0]
header = json.loads(data[8:8 + n])
end = max(v["data_offsets"][1] for k, v in header.items() if k != "__metadata__")
if 8 + n + end != len(data):
    sys.exit("mpi-check: FAIL: the last checkpoint is truncated")
print(f"mpi-check: OK: {sys.argv[2]}, the last checkpoint (step {header['__metadata__']['step']}) is intact")
PY
}

# SIGKILL one rank mid-run: the job must end (no hang) and last.safetensors must stay loadable.
rm -rf "$work/killed"
( rc=0; "${mpi[@]}" "$bin" train "${common[@]}" --out "$work/killed" --threads 1 --steps 100000 > "$work/k.log" 2>&1 || rc=$?
  echo "$rc" > "$work/k.rc" ) &
for _ in $(seq 1 600); do [ -f "$work/killed/last.safetensors" ] && break; sleep 0.5; done
[ -f "$work/killed/last.safetensors" ] || { echo "mpi-check: FAIL: no checkpoint within 300 s"; cat "$work/k.log"; exit 1; }
# The ranks, not mpirun: their command line starts with the binary.
victim=$(pgrep -f "^$bin train .*$work/killed" | tail -n 1)
[ -n "$victim" ] || { echo "mpi-check: FAIL: no rank process found"; exit 1; }
kill -KILL "$victim"
killed_at=$(date +%s.%N)
for _ in $(seq 1 120); do [ -f "$work/k.rc" ] && break; sleep 0.5; done
if [ ! -f "$work/k.rc" ]; then echo "mpi-check: FAIL: the job still runs 60 s after a rank was killed"; exit 1; fi
rc=$(cat "$work/k.rc")
echo "mpi-check: the job ended $(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$killed_at" "$(date +%s.%N)") s after the SIGKILL, exit code $rc"
[ "$rc" != 0 ] || { echo "mpi-check: FAIL: the job exited 0 after a rank was killed"; exit 1; }
check_intact "$work/killed/last.safetensors" "a rank killed with SIGKILL ended the job (exit code given)"
grep -m1 "mpirun noticed" "$work/k.log" || true

# SIGSTOP one rank mid-run (a hung rank: alive, silent): the watchdog of the rank waiting for it must end
# the job within PANOSTER_SYNC_TIMEOUT_S (plus a few seconds), with a message naming the rank and what it
# waited for, and the last checkpoint must stay intact.
rm -rf "$work/stopped" "$work/s.rc"
limit=10
( rc=0; "${mpi[@]}" -x PANOSTER_SYNC_TIMEOUT_S=$limit "$bin" train "${common[@]}" --out "$work/stopped" --threads 1 \
    --steps 100000 > "$work/s.log" 2>&1 || rc=$?
  echo "$rc" > "$work/s.rc" ) &
for _ in $(seq 1 600); do [ -f "$work/stopped/last.safetensors" ] && break; sleep 0.5; done
[ -f "$work/stopped/last.safetensors" ] || { echo "mpi-check: FAIL: no checkpoint within 300 s"; cat "$work/s.log"; exit 1; }
# Rank 1, found by the rank mpirun gave it in its environment.
victim=""
for p in $(pgrep -f "^$bin train .*$work/stopped"); do
  if tr '\0' '\n' < "/proc/$p/environ" 2>/dev/null | grep -qx "OMPI_COMM_WORLD_RANK=1"; then victim=$p; fi
done
[ -n "$victim" ] || { echo "mpi-check: FAIL: no rank-1 process found"; exit 1; }
kill -STOP "$victim"
stopped_at=$(date +%s.%N)
for _ in $(seq 1 $((2 * (limit + 30)))); do [ -f "$work/s.rc" ] && break; sleep 0.5; done
# Whatever happened, the stopped process must not outlive the check.
kill -CONT "$victim" 2>/dev/null || true
if [ ! -f "$work/s.rc" ]; then
  kill -KILL "$victim" 2>/dev/null || true
  echo "mpi-check: FAIL: the job still runs $((limit + 30)) s after a rank was stopped"; exit 1
fi
rc=$(cat "$work/s.rc")
took=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$stopped_at" "$(date +%s.%N)")
echo "mpi-check: the job ended $took s after the SIGSTOP (watchdog limit $limit s), exit code $rc"
[ "$rc" != 0 ] || { echo "mpi-check: FAIL: the job exited 0 after a rank was stopped"; exit 1; }
if ! grep -q "^error: rank 0: no answer from rank 1 for $limit s while" "$work/s.log"; then
  echo "mpi-check: FAIL: no watchdog message naming the waiting rank and the stopped one"; cat "$work/s.log"; exit 1
fi
grep -m1 "^error: rank 0: no answer" "$work/s.log" | cut -c1-240
check_intact "$work/stopped/last.safetensors" "a rank stopped with SIGSTOP ended the job within the watchdog's limit"

# A bad scan on one rank: every rank stops at that step, rank 0 names the rank and the file, no hang.
rm -rf "$work/bad" "$work/badrun"
cp -r "$work/cache/"synthetic-* "$work/bad"
# One step on the intact copy (the dataset statistics read every scan), then break a scan and resume.
"${mpi[@]}" "$bin" train "${common[@]}" --data "$work/bad" --out "$work/badrun" --threads 1 --steps 1 > "$work/bad.log" 2>&1 || { cat "$work/bad.log"; exit 1; }
printf 'trunc' > "$work/bad/sequences/00/velodyne/000003.bin"
rc=0
timeout 120 "${mpi[@]}" "$bin" train --resume --out "$work/badrun" --threads 1 --steps 9 --quiet > "$work/bad.log" 2>&1 || rc=$?
if [ "$rc" = 0 ] || [ "$rc" = 124 ] || ! grep -q "^error: rank [01]: step .*000003.bin" "$work/bad.log"; then
  echo "mpi-check: FAIL: a bad scan on one rank did not stop the job with rank 0's message (exit $rc)"; cat "$work/bad.log"; exit 1
fi
echo "mpi-check: OK: a bad scan on one rank stopped the job (exit $rc) with rank 0's message:"
grep -m1 "^error: rank [01]: step .*000003.bin" "$work/bad.log" | cut -c1-240

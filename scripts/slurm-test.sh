#!/usr/bin/env bash
# Integration test of `coadapt sweep --emit slurm` against a real Slurm: a one-node cluster on
# loopback (munged + slurmctld + slurmd, Debian's slurm-wlm and munge, installed with apt-get
# when missing), a 2-task job array of `smoke` runs submitted with `sbatch --wait`, and a check
# that both runs finished in the sweep's layout.
#
#   scripts/slurm-test.sh              # builds target/release/coadapt (or $CARGO_TARGET_DIR's)
#   COADAPT_BIN=path/to/coadapt scripts/slurm-test.sh
#
# Needs root (apt-get, daemons). Every daemon runs on a private config, key, socket and state
# folder in a temp directory, and is stopped on exit. Ports: $SLURM_TEST_PORT and the next one
# (default 6817, 6818). Never passes silently: if Slurm cannot be installed or started it exits
# non-zero and says why. The last line is `slurm: 1 passed, 0 failed` or `slurm: 0 passed, 1 failed`.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
started=$SECONDS
work=""
coadapt=""
pids=()

log() { echo "slurm-test: $*" >&2; }

# Prints the daemons' logs (the why of most failures), then the verdict.
fail() {
  log "FAILED: $*"
  if [[ -n "$work" ]]; then
    for f in "$work"/log/*.log "$work"/out/.sweep/slurm/*.out; do
      [[ -f "$f" ]] || continue
      echo "---- $f (last 30 lines)" >&2
      tail -n 30 "$f" >&2
    done
  fi
  echo "slurm: 0 passed, 1 failed"
  exit 1
}

cleanup() {
  local pid
  # Stop the daemons we started, newest first, by their ids.
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    pid="${pids[i]}"
    kill "$pid" 2>/dev/null || true
  done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  [[ -n "$work" && -z "${SLURM_TEST_KEEP:-}" ]] && rm -rf "$work"
  return 0
}
trap cleanup EXIT
trap 'fail "interrupted"' INT TERM

install_slurm() {
  local missing=()
  for cmd in munged slurmctld slurmd sbatch sinfo; do
    command -v "$cmd" >/dev/null || missing+=("$cmd")
  done
  [[ ${#missing[@]} -eq 0 ]] && return 0
  log "missing ${missing[*]}: installing slurm-wlm and munge with apt-get"
  [[ $EUID -eq 0 ]] || fail "cannot install Slurm: not root (run as root, or install slurm-wlm and munge)"
  command -v apt-get >/dev/null || fail "cannot install Slurm: no apt-get on this system"
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-get install -y --no-install-recommends slurm-wlm munge >"$work/log/apt.log" 2>&1; then
    apt-get update >>"$work/log/apt.log" 2>&1 || fail "cannot install Slurm: apt-get update failed (no package registry?)"
    apt-get install -y --no-install-recommends slurm-wlm munge >>"$work/log/apt.log" 2>&1 \
      || fail "cannot install Slurm: apt-get install slurm-wlm munge failed, see $work/log/apt.log"
  fi
  for cmd in munged slurmctld slurmd sbatch sinfo; do
    command -v "$cmd" >/dev/null || fail "cannot install Slurm: $cmd still missing after apt-get"
  done
}

# Sets $coadapt: $COADAPT_BIN, or the release binary, built here.
find_coadapt() {
  if [[ -n "${COADAPT_BIN:-}" ]]; then
    [[ -x "$COADAPT_BIN" ]] || fail "COADAPT_BIN=$COADAPT_BIN is not an executable"
    coadapt="$(realpath "$COADAPT_BIN")"
    return
  fi
  log "building the release binary"
  (cd "$root" && cargo build --release -p coadapt-cli >&2) || fail "cargo build --release -p coadapt-cli failed"
  coadapt="$(realpath "${CARGO_TARGET_DIR:-$root/target}/release/coadapt")"
}

start_munge() {
  mkdir -p "$work/munge" "$work/munge-key"
  chmod 755 "$work/munge"
  chmod 700 "$work/munge-key"
  dd if=/dev/urandom of="$work/munge-key/munge.key" bs=1024 count=1 status=none
  chmod 400 "$work/munge-key/munge.key"
  # --force: munged refuses to run as root, or with a socket outside /run, without it.
  munged --foreground --force --key-file="$work/munge-key/munge.key" --socket="$work/munge/socket" \
    --pid-file="$work/munge/munged.pid" --seed-file="$work/munge-key/seed" >"$work/log/munged.log" 2>&1 &
  pids+=($!)
  for _ in $(seq 50); do [[ -S "$work/munge/socket" ]] && return 0; sleep 0.1; done
  fail "munged did not start (no socket $work/munge/socket)"
}

write_slurm_conf() {
  local port="${SLURM_TEST_PORT:-6817}"
  mkdir -p "$work/state" "$work/spool"
  cat >"$work/slurm.conf" <<EOF
ClusterName=coadapt-test
SlurmctldHost=localhost
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF="$work/slurm.conf"
}

start_slurm() {
  slurmctld -D -i -f "$SLURM_CONF" >>"$work/log/slurmctld.out" 2>&1 &
  pids+=($!)
  slurmd -D -N localhost -f "$SLURM_CONF" >>"$work/log/slurmd.out" 2>&1 &
  pids+=($!)
  local state=""
  for _ in $(seq 60); do
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null || fail "a Slurm daemon exited at start (pid $pid)"; done
    state="$(sinfo -h -n localhost -o %t 2>/dev/null || true)"
    [[ "$state" == idle ]] && return 0
    sleep 1
  done
  fail "the node did not become idle within 60 s (sinfo says '${state:-nothing}')"
}

run_array() {
  local out="$work/out"
  "$coadapt" sweep --config "$root/configs/sweeps/smoke.toml" --out "$out" --emit slurm --time 10 --cpus-per-task 1 \
    || fail "coadapt sweep --emit slurm failed"
  grep -qx '#SBATCH --array=0-1' "$out/sweep.sbatch" || fail "the emitted script is not a 2-task array: $(cat "$out/sweep.sbatch")"
  log "submitting $out/sweep.sbatch"
  local submitted
  submitted="$(cd "$work" && timeout 600 sbatch --wait --parsable "$out/sweep.sbatch")" \
    || fail "sbatch --wait failed (job ${submitted:-?}): an array task failed or Slurm stopped"
  log "job $submitted finished"
  local n=0
  for seed in 0 1; do
    local run="$out/smoke/half-cheetah/seed-$seed"
    [[ -f "$run/DONE" ]] || fail "$run has no DONE"
    [[ -s "$run/designs.csv" ]] || fail "$run has no designs.csv"
    [[ -f "$out/.sweep/slurm/${submitted}_$seed.out" ]] || fail "no Slurm output of array task $seed"
    n=$((n + 1))
  done
  log "both array tasks wrote finished runs ($n/2)"
}

main() {
  work="$(mktemp -d /tmp/coadapt-slurm.XXXXXX)"
  mkdir -p "$work/log"
  install_slurm
  find_coadapt
  start_munge
  write_slurm_conf
  start_slurm
  log "Slurm is up ($(sinfo --version)) after $((SECONDS - started)) s"
  run_array
  log "passed in $((SECONDS - started)) s"
  echo "slurm: 1 passed, 0 failed"
}

main "$@"

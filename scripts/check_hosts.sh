#!/usr/bin/env bash
# Run every native FMU in two third-party FMI hosts built by hand (docs/interop.md, "fmusim and the FMU
# Compliance Checker"): fmusim (Reference-FMUs) and fmuCheck (FMU Compliance Checker, FMI Library).
# A manual check, not a test: CI cannot fetch or build these tools.
#
#   bash scripts/check_hosts.sh FMUSIM FMUCHECK [FMU_DIR]     (FMU_DIR defaults to fmus)
#
# For each FMU: both hosts run it under `env -i` (no Python anywhere in the environment), co-simulation
# (and, at the end, DiamondRobot in Model Exchange),
# 3 s at 1 ms, with the same constant inputs; the FMU must log no warning or error and the host must
# exit 0 (fmuCheck: its summary must count 0 warnings and 0 errors, FMU's and checker's); then each
# host's CSV is compared with the same FMU run by FMPy (fmpy.fmi2, .venv) on that host's own time grid
# (fmusim steps from n*h to (n+1)*h, so h varies by an ulp; fmuCheck accumulates t += h and
# shortens the last step to 3 - t, ~2e-13 off 1 ms, and its interpolated inputs can be an ulp off).
# The same binary gets the same calls, so the numbers must agree to the CSV's printing precision (fmusim
# prints 16 significant digits: a relative error <= 5e-16; fmuCheck prints 17, which round-trips; the
# bound is 1e-15 for both). A controller recomputes its ZOH whenever h changes, so an ulp in h shows.
# Then the discard path: the FMU's first input NaN, every doStep is refused (fmi2Discard, a message naming
# the input); each host must end by itself after exactly one refused step (neither host changes the step
# size or the inputs on a retry, so a second refusal is a retry that cannot succeed; fmusim retries while
# the FMU answers fmi2Terminated = fmi2False) and show the FMU's message.
# Every host run is bounded (time, virtual memory, log size): a host retrying forever must not fill the
# machine. Prints one line per FMU, host and check; exits 1 if any check fails. Scratch files go to a temp
# folder.
# Model Exchange: an FMU whose model description has <ModelExchange> (DiamondRobot, once it implements it)
# is also run by both hosts with --interface-type me / -k me, same inputs, 3 s: exit 0, no FMU warning or
# error, fmuCheck's summary 0/0 ("me" lines; its numbers come from the hosts' own solvers, not compared).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 2 ] || [ $# -gt 3 ]; then
  echo "usage: bash scripts/check_hosts.sh FMUSIM FMUCHECK [FMU_DIR]" >&2; exit 2
fi
fmusim=$(readlink -f "$1"); fmucheck=$(readlink -f "$2"); fmudir=${3:-fmus}
for exe in "$fmusim" "$fmucheck"; do
  [ -x "$exe" ] || { echo "check_hosts.sh: $exe is not an executable file" >&2; exit 2; }
done
work=$(mktemp -d "${TMPDIR:-/tmp}/eyecosim-hosts.XXXXXX")
trap 'rm -rf "$work"' EXIT

# Bounds of every host run: a normal run takes 0.1 s (native) to 20 s (pythonfmu flavour, loaded machine);
# fmusim's retry loop grows by ~100 MB/s and logs ~3 MB/s, so the log cap ends it within a second.
LIMIT_S=120; LIMIT_KB=4000000; LOG_BYTES=1000000
bounded() {  # bounded LOG CMD...: CMD under env -i (no Python in the environment), output's head to LOG
  local log=$1; shift
  ( ulimit -v "$LIMIT_KB"; timeout "$LIMIT_S" env -i "$@" 2>&1 | head -c "$LOG_BYTES" > "$log"
    exit "${PIPESTATUS[0]}" )
}
killed() {  # killed RC: the exit status of a run ended by the bounds (timeout, SIGKILL, SIGPIPE of the cap)
  [ "$1" -eq 124 ] || [ "$1" -eq 137 ] || [ "$1" -eq 141 ]
}

# Constant inputs per FMU (name=value); the same for both hosts and FMPy.
declare -A inputs=(
  [DiamondRobot]="u1=0.1 u2=0.05"
  [Hinf]="r1=0.1 r2=0.05" [MuFull]="r1=0.1 r2=0.05" [MuReduced]="r1=0.1 r2=0.05"
  [MuPaper]="r1=0.1 r2=0.05" [PID]="r1=0.1 r2=0.05"
  [Saturation]="in1=2 in2=-0.3"
  [Reference]=""
)
fail=0
for name in DiamondRobot Hinf MuFull MuReduced MuPaper PID Saturation Reference; do
  fmu="$fmudir/$name.fmu"
  [ -f "$fmu" ] || { echo "FAIL $name: $fmu does not exist"; fail=1; continue; }
  fmu=$(readlink -f "$fmu")
  starts=(); header="time"; row0="0"; row1="3"; nan_starts=(); nan_row=""
  for kv in ${inputs[$name]}; do
    starts+=(--start-value "${kv%%=*}" "${kv#*=}")
    header+=",${kv%%=*}"; row0+=",${kv#*=}"; row1+=",${kv#*=}"
    value=${kv#*=}; [ ${#nan_starts[@]} -eq 0 ] && value=nan   # the first input NaN
    nan_starts+=(--start-value "${kv%%=*}" "$value"); nan_row+=",$value"
  done
  printf '%s\n%s\n%s\n' "$header" "$row0" "$row1" > "$work/$name.in.csv"
  printf '%s\n0%s\n3%s\n' "$header" "$nan_row" "$nan_row" > "$work/$name.nan.csv"

  # fmusim: FMU log messages go to stdout; FMU status != OK makes it exit non-zero.
  set +e
  bounded "$work/$name.fmusim.log" "$fmusim" --interface-type cs --stop-time 3 --output-interval 0.001 \
    "${starts[@]}" --logging-on --log-level warning --output-file "$work/$name.fmusim.csv" "$fmu"
  rc_sim=$?
  # fmuCheck: log level 3 (warnings); -n 0: a row at every step; the input file only if inputs.
  in_opt=(); [ -n "${inputs[$name]}" ] && in_opt=(-i "$work/$name.in.csv")
  bounded "$work/$name.fmucheck.out" "$fmucheck" -k cs -h 0.001 -s 3 -n 0 -l 3 "${in_opt[@]}" \
    -o "$work/$name.fmucheck.csv" -e "$work/$name.fmucheck.log" -t "$work" "$fmu"
  rc_chk=$?
  set -e
  if [ $rc_sim -ne 0 ] || [ -s "$work/$name.fmusim.log" ]; then
    echo "FAIL $name fmusim: exit $rc_sim; $(head -c 400 "$work/$name.fmusim.log")"; fail=1
  fi
  summary=$(grep -h -A3 "FMU check summary" "$work/$name.fmucheck.out" "$work/$name.fmucheck.log" \
    | tr '\n' ' ')
  if [ $rc_chk -ne 0 ] || ! grep -q "FMU reported:" <<<"$summary" \
      || grep -Eq "[1-9][0-9]* [Ww]arning|[1-9][0-9]* [Ee]rror" <<<"$summary"; then
    echo "FAIL $name fmuCheck: exit $rc_chk; $summary"; grep -E "WARNING|ERROR|FATAL" \
      "$work/$name.fmucheck.log" | head -5; fail=1
  fi
  .venv/bin/python - "$fmu" "$work/$name.fmusim.csv" "$work/$name.fmucheck.csv" ${inputs[$name]} <<'EOF' || fail=1
"""Compare each host's CSV with the same FMU run by FMPy (fmpy.fmi2) on the host's own time grid."""
import csv
import shutil
import sys

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

fmu, sim_csv, chk_csv, *kvs = sys.argv[1:]
name = fmu.rsplit("/", 1)[-1]
H, STOP = 0.001, 3.0
REL = 1e-15  # fmusim's CSV has 16 significant digits: rounding <= 5e-16 relative
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
starts = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in kvs}


def grid(host):
    """Communication points and step sizes as each host computes them (read from their sources)."""
    if host == "fmusim":  # FMI2CSSimulation.c: t_n = n * h, step (n + 1) * h - t_n (varies by an ulp)
        n = round(STOP / H)
        return [(i * H, (i + 1) * H - i * H) for i in range(n)]
    steps, t = [], 0.0  # fmuCheck's fmi2_cs_sim.c: t += h; the last step is tend - t
    while t < STOP:
        h = H
        if t + h > STOP - 1e-3 * H:
            h = STOP - t
        steps.append((t, h))
        t = t + H if h == H else STOP
    return steps


def applied(host, v, t):
    """The input value a host sets before the step from t: fmuCheck interpolates its input file (rows
    at 0 and STOP) as v1 * (1 - lam) + v2 * lam (fmi2_input_reader.c), which can be an ulp off v."""
    if host == "fmusim":
        return v
    lam = 0.0 if t <= 0.0 else 1.0 if t >= STOP else (t - 0.0) / (STOP - 0.0)
    return v * (1.0 - lam) + v * lam


def reference(host):
    """Outputs at t=0 and after every step, the inputs set before every step as the hosts do."""
    unzipdir = extract(fmu)
    try:
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="ref")
        s.instantiate()
        s.setReal([vr[k] for k in starts], list(starts.values()))
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        ovr = [vr[o] for o in outs]
        rows = [s.getReal(ovr)]
        for t, h in grid(host):
            if starts:
                s.setReal([vr[k] for k in starts], [applied(host, v, t) for v in starts.values()])
            s.doStep(t, h)
            rows.append(s.getReal(ovr))
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return np.array(rows, dtype=float)


failed = False
for host, path in (("fmusim", sim_csv), ("fmuCheck", chk_csv)):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = [h.strip().strip('"') for h in rows[0]]
    ref = reference(host)
    if len(rows) - 1 != len(ref) or any(o not in head for o in outs):
        print(f"FAIL {name} {host}: {len(rows) - 1} rows, FMPy {len(ref)}; columns {head}")
        failed = True
        continue
    x = np.array([[float(r[head.index(o)]) for o in outs] for r in rows[1:]])
    err = np.abs(x - ref) / np.maximum(np.abs(ref), np.finfo(float).tiny)
    err[x == ref] = 0.0
    worst = float(err.max())
    where = f" ({outs[int(np.argmax(err.max(axis=0)))]})" if worst > 0 else ""
    ok = worst <= REL
    failed |= not ok
    print(f"{'ok  ' if ok else 'FAIL'} {name} {host}: {len(x)} rows, {len(outs)} outputs, "
          f"max rel. diff to FMPy {worst:.1e}{where}")
sys.exit(1 if failed else 0)
EOF
  if unzip -p "$fmu" modelDescription.xml | grep -q "<ModelExchange"; then
    set +e
    bounded "$work/$name.me.fmusim.log" "$fmusim" --interface-type me --stop-time 3 --output-interval 0.001 \
      "${starts[@]}" --logging-on --log-level warning --output-file "$work/$name.me.fmusim.csv" "$fmu"
    rc_sim=$?
    bounded "$work/$name.me.fmucheck.out" "$fmucheck" -k me -h 0.001 -s 3 -n 0 -l 3 "${in_opt[@]}" \
      -o "$work/$name.me.fmucheck.csv" -e "$work/$name.me.fmucheck.log" -t "$work" "$fmu"
    rc_chk=$?
    set -e
    if [ $rc_sim -ne 0 ] || [ -s "$work/$name.me.fmusim.log" ]; then
      echo "FAIL $name fmusim me: exit $rc_sim; $(head -c 400 "$work/$name.me.fmusim.log")"; fail=1
    else
      echo "ok   $name fmusim me: exit 0, no FMU message, $(($(wc -l < "$work/$name.me.fmusim.csv") - 1)) rows"
    fi
    summary=$(grep -h -A3 "FMU check summary" "$work/$name.me.fmucheck.out" "$work/$name.me.fmucheck.log" \
      | tr '\n' ' ')
    if [ $rc_chk -ne 0 ] || ! grep -q "FMU reported:" <<<"$summary" \
        || grep -Eq "[1-9][0-9]* [Ww]arning|[1-9][0-9]* [Ee]rror" <<<"$summary"; then
      echo "FAIL $name fmuCheck me: exit $rc_chk; $summary"; fail=1
    else
      echo "ok   $name fmuCheck me: exit 0, 0 warnings and errors"
    fi
  fi
  [ -n "${inputs[$name]}" ] || continue   # Reference has no input to make NaN
  set +e
  bounded "$work/$name.nan.fmusim.log" "$fmusim" --interface-type cs --stop-time 3 --output-interval 0.001 \
    "${nan_starts[@]}" --logging-on --log-level warning --output-file "$work/$name.nan.fmusim.csv" "$fmu"
  rc_sim=$?
  bounded "$work/$name.nan.fmucheck.out" "$fmucheck" -k cs -h 0.001 -s 3 -n 0 -l 3 -i "$work/$name.nan.csv" \
    -o "$work/$name.nan.fmucheck.csv" -e "$work/$name.nan.fmucheck.log" -t "$work" "$fmu"
  rc_chk=$?
  set -e
  for host in fmusim fmuCheck; do
    if [ $host = fmusim ]; then rc=$rc_sim; log="$work/$name.nan.fmusim.log"
    else rc=$rc_chk; log="$work/$name.nan.fmucheck.log"; fi
    refused=$(grep -c "expected a finite number" "$log" || true)
    if killed "$rc" || [ "$refused" -ne 1 ]; then
      how="exit $rc"; killed "$rc" && how="stopped by the bounds (exit $rc: ${LIMIT_S} s, ${LIMIT_KB} kB, ${LOG_BYTES} B log)"
      echo "FAIL $name.fmu $host discard: $how after $refused refused steps (FMU messages); first:" \
        "$(grep -m1 "expected a finite number" "$log" | head -c 300)"; fail=1
    else
      echo "ok   $name.fmu $host discard: ended by itself (exit $rc) after 1 refused step:" \
        "$(grep -m1 -o "input [^ ]* = nan; expected a finite number" "$log")"
    fi
  done
done

# Model Exchange (DiamondRobot only: the native flavour's ME interface, issue 16 item 5): both hosts
# integrate it (fmusim: CVode; fmuCheck: its fixed-step explicit Euler, h = 1 ms) 3 s with the same
# constant inputs; each must exit 0 with no FMU message and (fmuCheck) 0 warnings and 0 errors. At 3 s
# the loop has all but settled at the commands: both hosts' final y1, y2 must equal the co-simulation
# run's within 1e-6 rad (the settled state does not depend on the integrator; what is left of the
# transient at 3 s is e^(-zeta wn 3 s) ~ 1e-6 of the 0.1 rad step, zeta wn = Kd/2 ~ 4.5 1/s, and
# the integrators differ in it by a fraction of that: 1.1e-8 rad measured).
name=DiamondRobot; fmu=$(readlink -f "$fmudir/$name.fmu")
set +e
bounded "$work/me.fmusim.log" "$fmusim" --interface-type me --stop-time 3 --output-interval 0.001 \
  --start-value u1 0.1 --start-value u2 0.05 --logging-on --log-level warning --output-file "$work/me.fmusim.csv" "$fmu"
rc_sim=$?
bounded "$work/me.fmucheck.out" "$fmucheck" -k me -h 0.001 -s 3 -n 0 -l 3 -i "$work/$name.in.csv" \
  -o "$work/me.fmucheck.csv" -e "$work/me.fmucheck.log" -t "$work" "$fmu"
rc_chk=$?
set -e
if [ $rc_sim -ne 0 ] || [ -s "$work/me.fmusim.log" ]; then
  echo "FAIL $name fmusim ME: exit $rc_sim; $(head -c 400 "$work/me.fmusim.log")"; fail=1
fi
summary=$(grep -h -A3 "FMU check summary" "$work/me.fmucheck.out" "$work/me.fmucheck.log" | tr '\n' ' ')
if [ $rc_chk -ne 0 ] || ! grep -q "FMU reported:" <<<"$summary" \
    || grep -Eq "[1-9][0-9]* [Ww]arning|[1-9][0-9]* [Ee]rror" <<<"$summary"; then
  echo "FAIL $name fmuCheck ME: exit $rc_chk; $summary"; fail=1
fi
.venv/bin/python - "$work/$name.fmusim.csv" "$work/me.fmusim.csv" "$work/me.fmucheck.csv" <<'EOF' || fail=1
"""The ME hosts' settled y1, y2 at 3 s against the co-simulation run's (fmusim, co-simulation)."""
import csv
import sys


def last(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = [h.strip().strip('"') for h in rows[0]]
    return [float(rows[-1][head.index(k)]) for k in ("y1", "y2")]


cs = last(sys.argv[1])
failed = False
for host, path in (("fmusim", sys.argv[2]), ("fmuCheck", sys.argv[3])):
    me = last(path)
    worst = max(abs(a - b) for a, b in zip(me, cs))
    failed |= worst > 1e-6
    print(f"{'ok  ' if worst <= 1e-6 else 'FAIL'} DiamondRobot {host} ME: y1, y2 at 3 s {me}, "
          f"co-simulation {cs}, max diff {worst:.1e} rad")
sys.exit(1 if failed else 0)
EOF
exit $fail

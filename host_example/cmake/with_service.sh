#!/usr/bin/env bash
# Runs a host program against a live `covrank serve`, as ctest does:
#   with_service.sh COVRANK SCENARIO PREFIX MODE [--expect-dead] -- PROGRAM ARGS...
# starts the service on a prefix made unique by this script's pid (PREFIX_<pid>), runs PROGRAM
# with every "@PREFIX@" argument replaced by it and COVRANK_PREFIX / COVRANK_SERVICE_PID set,
# then checks the service is still serving (unless --expect-dead: the program kills it), stops
# it with SIGTERM and removes the instance's files. The exit code is the program's, or 1 when the
# service died unexpectedly.
set -u
covrank=$1 scenario=$2 prefix="$3_$$" mode=$4
shift 4
expect_dead=0
if [ "${1:-}" = "--expect-dead" ]; then expect_dead=1; shift; fi
[ "${1:-}" = "--" ] && shift

cleanup() {
  if [ -n "${pid:-}" ] && kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.05; done
    kill -KILL "$pid" 2>/dev/null
  fi
  [ -n "${pid:-}" ] && wait "$pid" 2>/dev/null
  rm -f /dev/shm/covrank_"${prefix}"_* 2>/dev/null
  rm -rf /tmp/iceoryx2/covrank_"${prefix}"_* 2>/dev/null
}
trap cleanup EXIT

"$covrank" -q serve --scenario "$scenario" --prefix "$prefix" --mode "$mode" &
pid=$!

args=()
for a in "$@"; do args+=("${a//@PREFIX@/$prefix}"); done
COVRANK_PREFIX=$prefix COVRANK_SERVICE_PID=$pid "${args[@]}"
rc=$?

if [ "$expect_dead" = 0 ] && ! kill -0 "$pid" 2>/dev/null; then
  echo "with_service.sh: the service on $prefix is gone" >&2
  [ "$rc" = 0 ] && rc=1
fi
exit "$rc"

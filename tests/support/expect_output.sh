#!/usr/bin/env bash
# expect_output.sh fails|succeeds PATTERN COMMAND [ARGS...]: passes only when COMMAND ends as
# expected (fails: a non-zero exit status that is not a crash, no signal; succeeds: status 0)
# and what it printed has PATTERN (an extended grep regex) in it. A test of an error message
# then fails on a missing fixture or on another failure, and one of a table on a crash after it.
set -uo pipefail
want=$1 pattern=$2
shift 2
out=$("$@" 2>&1)
status=$?
printf '%s\n' "$out"
if [ "$status" -ge 128 ]; then
  echo "expect_output: killed by signal $((status - 128)) (a crash)"
  exit 1
fi
if [ "$want" = fails ] && [ "$status" -eq 0 ]; then
  echo "expect_output: exit status 0; a failure was expected"
  exit 1
fi
if [ "$want" = succeeds ] && [ "$status" -ne 0 ]; then
  echo "expect_output: exit status $status; success was expected"
  exit 1
fi
if ! grep -Eq -- "$pattern" <<<"$out"; then
  echo "expect_output: exit status $status, but the output lacks: $pattern"
  exit 1
fi
echo "expect_output: exit status $status with the expected output"

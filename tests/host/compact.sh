#!/usr/bin/env bash
# An add through the server lands in the index's journal (INDEX.adds) at once; jaguar-index info
# counts it; after the server stops, jaguar-index compact folds it into the file, and the
# reference is still there.
# Usage: compact.sh JAGUAR_SERVER JAGUAR_INDEX INDEX NEW_IMAGE
set -euo pipefail
server=$1 tool=$2 index=$3 image=$4
work=$(mktemp -d)
cp "$index" "$work/served.jgi"
(umask 077 && head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n' >"$work/token")
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$work/served.jgi" --token-file "$work/token"
trap 'kill -TERM "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$work" "$log"' EXIT
before=$("$tool" info "$work/served.jgi" | sed -n 's/^references: \([0-9]*\) .*/\1/p')
status=$(curl -sS -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $(cat "$work/token")" \
  -F image=@"$image" -F id=journalled-cover "http://127.0.0.1:$port/v1/images")
[ "$status" = 201 ] || { echo "the add answered $status"; cat "$log"; exit 1; }
[ -s "$work/served.jgi.adds" ] || { echo "no journal beside the index after the add"; exit 1; }
"$tool" info "$work/served.jgi" | grep -q "^added online: 1 of the references" ||
  { echo "jaguar-index info does not count the journalled add:"; "$tool" info "$work/served.jgi"; exit 1; }
"$tool" verify "$work/served.jgi" | grep -q "served.jgi.adds: ok (1 references added online" ||
  { echo "jaguar-index verify does not check the journal:"; "$tool" verify "$work/served.jgi"; exit 1; }
kill -TERM "$pid"
wait "$pid" || true
out=$("$tool" compact "$work/served.jgi" 2>&1)
echo "$out"
[[ "$out" == *"folded 1 references added online"* ]] || { echo "compact did not fold the add"; exit 1; }
[ ! -e "$work/served.jgi.adds" ] || { echo "the journal is still there after compact"; exit 1; }
after=$("$tool" info "$work/served.jgi" | sed -n 's/^references: \([0-9]*\) .*/\1/p')
[ "$after" -eq $((before + 1)) ] || { echo "references: $before before, $after after compact"; exit 1; }
"$tool" info "$work/served.jgi" | grep -q "^added online" && { echo "info still reports a journal"; exit 1; }
[[ "$("$tool" compact "$work/served.jgi" 2>&1)" == *"nothing to fold in"* ]] || { echo "a second compact did something"; exit 1; }
echo "compact ok: $before references, the add journalled, then folded in: $after"

#!/usr/bin/env bash
# The demo page at / in a real headless browser (Debian's chromium): it fetches the server's
# sample frame, sends it as a browser's FormData upload, and shows the answer with the
# reference's outline drawn on the frame (the page records both in data attributes).
# Usage: demo_page.sh JAGUAR_SERVER INDEX QUERY_JPEG EXPECTED_ID
set -euo pipefail
server=$1 index=$2 query=$3 expected=$4
browser=$(command -v chromium || command -v chromium-browser || true)
[ -n "$browser" ] || { echo "demo_page.sh: chromium is needed (apt-get install chromium)"; exit 1; }
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --demo-image "$query"
profile=$(mktemp -d)
trap 'kill -TERM "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; rm -rf "$log" "$profile"' EXIT
# The page's answer paragraph after it loaded with QUERY, its data attributes included.
# --no-sandbox: CI runs as root, where chromium's sandbox refuses to start.
answer_of() {
  timeout 120 "$browser" --headless --no-sandbox --disable-gpu --user-data-dir="$profile" \
    --virtual-time-budget=60000 --dump-dom "http://127.0.0.1:$port/?$1" 2>/dev/null |
    grep -o '<p id="answer"[^>]*>[^<]*' || true
}
answer=$(answer_of sample)
echo "$answer"
[[ "$answer" == *"data-match=\"$expected\""* && "$answer" == *'data-objects=""'* ]] ||
  { echo "the page did not show $expected (as the one-object answer)"; exit 1; }
outline=$(sed -n 's/.*data-outline="\([^"]*\)".*/\1/p' <<<"$answer")
points=$(wc -w <<<"$outline")
[ "$points" -eq 4 ] || { echo "the outline has $points corners, not 4: '$outline'"; exit 1; }
echo "demo page: recognised $expected and drew its outline ($outline)"
# ?all ticks "every object": the same frame answers its one cover as the objects list.
answer=$(answer_of "sample&all")
echo "$answer"
[[ "$answer" == *"data-match=\"$expected\""* && "$answer" == *'data-objects="1"'* ]] ||
  { echo "with every object ticked, the page did not show $expected as the one object"; exit 1; }
echo "demo page: every object: $expected"

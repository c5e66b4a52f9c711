#!/usr/bin/env bash
# Fuzzes the server's request path (fuzz/request_fuzzer.cpp: HTTP parsing with the server's
# limits, query and multipart decoding, image sniffing and decoding) with libFuzzer under
# AddressSanitizer and UndefinedBehaviorSanitizer, starting from the committed corpus.
# Usage: scripts/fuzz.sh [SECONDS] (default 60). Builds with clang in build-fuzz/; new inputs
# go to build-fuzz/corpus (the committed corpus is only read). Exit status 1 on a crash, a
# leak, a sanitizer report or a hang (-timeout), with the input that caused it in build-fuzz/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ is needed (apt-get install clang)"; exit 1; }
cmake -S fuzz -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build build-fuzz >/dev/null
mkdir -p build-fuzz/corpus
cd build-fuzz
# -rss_limit_mb: a request may not make the parser hold more (bodies are limited to 1 MiB here).
set +e
./jaguar-fuzz-request corpus ../fuzz/corpus/request -max_total_time="$seconds" -timeout=10 \
  -rss_limit_mb=1024 -max_len=65536 -print_final_stats=1 >fuzz.log 2>&1
status=$?
set -e
grep -E "^(#[0-9]+ *(DONE|INITED)|stat::number_of_executed_units|stat::peak_rss_mb)|ERROR|SUMMARY|runtime error" fuzz.log || true
if [ "$status" -ne 0 ]; then echo "fuzz.sh: the fuzzer failed (status $status); see build-fuzz/fuzz.log"; fi
exit "$status"

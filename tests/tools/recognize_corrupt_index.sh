#!/usr/bin/env bash
# jaguar-recognize refuses an index whose sections fail their checksums (as the server and
# jaguar-index verify do), naming the section, rather than answering from damaged data.
# Usage: recognize_corrupt_index.sh JAGUAR_RECOGNIZE INDEX IMAGE
set -euo pipefail
recognize=$1 index=$2 image=$3
copy=$(mktemp --suffix=.jgi)
trap 'rm -f "$copy"' EXIT
cp "$index" "$copy"
middle=$(($(stat -c %s "$copy") / 2))  # inside the largest section, the descriptors
printf '\x5a' | dd of="$copy" bs=1 seek="$middle" conv=notrunc status=none
cmp -s "$index" "$copy" && printf '\xa5' | dd of="$copy" bs=1 seek="$middle" conv=notrunc status=none
exec bash "$(dirname "$0")/../support/expect_output.sh" fails "section [a-z]+: corrupted \(checksum mismatch\)" \
  "$recognize" --index "$copy" --backend cpu --allow-other-extractor "$image"

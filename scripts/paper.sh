#!/usr/bin/env bash
# The paper's experiments, one command each (after scripts/build.sh):
#   bash scripts/paper.sh synth      # 10,000 synthetic covers + 1,800 query photos (600 published)
#   bash scripts/paper.sh index      # two indexes: the 10,000 synthetic covers alone (synthetic
#                                    # queries), and all ../shared/data/refs + them (real queries)
#   bash scripts/paper.sh accuracy   # jaguar-eval: synthetic queries and every real query set
#   bash scripts/paper.sh heldout    # jaguar-eval on the generator's next 1,200 queries (held out)
#   bash scripts/paper.sh latency    # jaguar-bench latency: per stage, Vulkan vs CPU, 100 requests
#   bash scripts/paper.sh scaling    # jaguar-bench scaling: 1..10 clients, 1..10 server processes
# Environment: DATA (default ../shared/data), WORK (default build/paper: the set and the
# indexes, ~11 GB with the default 4 tilted views), DOCS (default docs: plots and JSON), BACKEND for accuracy (default cpu).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-../shared/data}
WORK=${WORK:-build/paper}
DOCS=${DOCS:-docs}
BACKEND=${BACKEND:-cpu}
bin=build
index="$WORK/all-refs-plus-synthetic.jgi"
synth_index="$WORK/synth10k.jgi"
mkdir -p "$WORK" "$DOCS"
need() { [ -e "$1" ] || { echo "paper.sh: $1 is missing: $2" >&2; exit 1; }; }

case "${1:-}" in
  synth)
    need "$DATA/refs/imagenet" "the real photos (see ../shared/data/README.md)"
    # Clutter and the covers of `none` queries come from other photos than the covers' crops:
    # otherwise a frame's clutter shows indexed content and the ground truth is ambiguous.
    # 1,800 queries: the first 600 (queries.csv) are the published set, the next two 600 are
    # held out (queries_validation.csv, queries_test.csv; see `heldout`).
    "$bin/tools/jaguar-synth" --out "$WORK/synth10k" --covers 10000 --query-count 1800 \
      --sources "$DATA/refs/imagenet" --clutter "$DATA/refs/dvd" --clutter "$DATA/refs/paintings" \
      --clutter "$DATA/refs/books" --preview "$DOCS/synth_preview.png"
    csv="$WORK/synth10k/queries.csv"
    rows() { awk -v from="$1" -v to="$2" 'NR == 1 || (NR - 1 >= from && NR - 1 <= to)' "$csv"; }  # header + rows from..to
    rows 601 1200 > "$WORK/synth10k/queries_validation.csv"
    rows 1201 1800 > "$WORK/synth10k/queries_test.csv"
    rows 1 600 > "$csv.tmp" && mv "$csv.tmp" "$csv"
    ;;
  index)
    need "$WORK/synth10k/covers.csv" "run: bash scripts/paper.sh synth"
    need "$DATA/refs" "the real photos"
    # The synthetic queries' clutter is cut from refs/{dvd,paintings,books} photos: against an
    # index holding those, a query would rightly show indexed objects besides its cover.
    "$bin/index_builder/jaguar-index" build --images "$WORK/synth10k/covers.csv" --out "$synth_index" --backend cpu
    # The real references on their own (no vocabulary), merged from their stored features into
    # a copy of the synthetic index, whose vocabulary is then trained again on all of them: the
    # 10,000 covers are extracted once. (The PCA and GMM stay those of the synthetic covers.)
    "$bin/index_builder/jaguar-index" build --images "$DATA/refs" --out "$WORK/refs.jgi" --backend cpu --no-vocabulary
    cp "$synth_index" "$index.tmp"
    "$bin/index_builder/jaguar-index" merge "$index.tmp" "$WORK/refs.jgi"
    "$bin/index_builder/jaguar-index" vocab "$index.tmp"
    mv "$index.tmp" "$index"
    ;;
  accuracy)
    need "$index" "run: bash scripts/paper.sh index"
    # Both shortlists side by side (--mode voting,paper is the default), failures as galleries.
    "$bin/tools/jaguar-eval" --index "$synth_index" --queries "$WORK/synth10k/queries.csv" --k 1-10 --threads 2 \
      --backend "$BACKEND" --allow-other-extractor --plot "$DOCS/accuracy_synthetic.png" --json "$DOCS/accuracy_synthetic.json" \
      --gallery "$DOCS/failures_synthetic.png" --references "$WORK/synth10k/covers.csv"
    for set in smvs dvd books paintings; do
      echo "== queries/$set"
      "$bin/tools/jaguar-eval" --index "$index" --queries "$DATA/queries/$set/labels.csv" --k 1-10 --threads 2 \
        --backend "$BACKEND" --allow-other-extractor --plot "$DOCS/accuracy_$set.png" --json "$DOCS/accuracy_$set.json" \
        --group-by-prefix --gallery "$DOCS/failures_$set.png" --references "$DATA/refs"
    done
    ;;
  heldout)
    need "$synth_index" "run: bash scripts/paper.sh index"
    need "$WORK/synth10k/queries_test.csv" "run: bash scripts/paper.sh synth"
    # Queries no setting was chosen on (test) and those the verification checks were chosen
    # on besides the published ones (validation); the default voting shortlist.
    for set in validation test; do
      echo "== synthetic $set"
      "$bin/tools/jaguar-eval" --index "$synth_index" --queries "$WORK/synth10k/queries_$set.csv" --k 1-10 \
        --mode voting --threads 2 --backend "$BACKEND" --allow-other-extractor --json "$DOCS/accuracy_synthetic_$set.json"
    done
    ;;
  latency)
    need "$synth_index" "run: bash scripts/paper.sh index"
    # The default (voting) and the paper's shortlist, one run after the other.
    "$bin/tools/jaguar-bench" latency --index "$synth_index" "$WORK/synth10k/queries.csv" --requests 100 \
      --json "$DOCS/latency.json"
    "$bin/tools/jaguar-bench" latency --index "$synth_index" "$WORK/synth10k/queries.csv" --requests 100 \
      --mode paper --json "$DOCS/latency_paper.json"
    ;;
  scaling)
    need "$synth_index" "run: bash scripts/paper.sh index"
    "$bin/tools/jaguar-bench" scaling --index "$synth_index" "$WORK/synth10k/queries.csv" --max 10 --requests 30 \
      --backend vulkan --plot "$DOCS/scaling.png" --json "$DOCS/scaling.json"
    ;;
  *)
    awk 'NR > 1 && !/^#/ { exit } NR > 1' "$0" | sed 's/^# \{0,1\}//'  # the comment block above
    exit 2
    ;;
esac

#!/usr/bin/env bash
# Regenerates data/models/demo_tracker.safetensors, the trained tracker model shipped in the repository:
# the README's demo (scripts/demo.sh: the demo's small configs, trained on the bundled data) and then
# `sparsepose export` of its sequence run, with the commit and the command recorded in the file's metadata.
# Run it from a clean checkout whenever the models or the tracker-model format change, and commit the file.
#   bash scripts/make_demo_tracker.sh            (trains into sparsepose-demo/, about 5-8 minutes on 2 cores)
#   bash scripts/make_demo_tracker.sh --reuse    (exports an existing sparsepose-demo/ instead)
# The weights are trained on AMASS data and carry its non-commercial licence (data/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
out=data/models/demo_tracker.safetensors
commit=$(git rev-parse HEAD 2>/dev/null || echo unknown)
dirty=""
git diff --quiet HEAD -- include tools configs data/splits 2>/dev/null || dirty=" (with uncommitted changes)"
if [ "${1:-}" != "--reuse" ]; then
  bash scripts/demo.sh --out sparsepose-demo --force
fi
[ -d sparsepose-demo/runs/ours/seed1/sequence ] || { echo "make_demo_tracker: sparsepose-demo/runs/ours/seed1/sequence is missing (run without --reuse)" >&2; exit 2; }
# Relative run paths: they are recorded in the metadata, and the file must not name this machine's folders.
build-demo/tools/sparsepose export --seq sparsepose-demo/runs/ours/seed1/sequence --sparse sparsepose-demo/runs/ours/seed1/sparse \
  --prior sparsepose-demo/runs/ours/seed1/prior --out "$out" \
  --meta "source_commit=$commit$dirty" \
  --meta "produced_by=bash scripts/make_demo_tracker.sh (sparsepose demo: configs/small.json on the bundled data and split, then sparsepose export)" \
  --meta "licence=trained on AMASS motion capture: AMASS non-commercial licence (data/README.md)"
ls -l "$out"

#!/usr/bin/env bash
# The HTML viewer in a real headless browser (Debian's chromium; scripts/deps.sh installs it).
#   viewer_browser_test.sh TOOL DATA_DIR OUT_DIR
# For each case it runs `sparsepose view`, loads the page with `chromium --headless --dump-dom` and reads
# the page's self-check (<pre id="selfcheck">, io/html_viewer.hpp): no script error or console.error,
# canvas pixels of both skeleton colours present, an `input` event on the frame slider changed the
# picture (pixel hash), a drag on the canvas turned the camera and changed the picture, Overlay changed
# it and both colours show there too. The last cases go through the user's path: `sparsepose track` of a
# bundled AMASS file with the shipped model, written as BVH and as a pose stream, each viewed against
# that AMASS file (both views must report the same mean error, a plausible one). Exit 0 pass, 1 fail, 77 skipped (only when SPARSEPOSE_SKIP_BROWSER_TESTS=1
# and not in CI; in CI a missing chromium is a failure).
set -u
TOOL=$1 DATA=$2 OUT=$3
ROOT=$(cd "$DATA/../.." && pwd)
mkdir -p "$OUT"

CHROMIUM=${SPARSEPOSE_CHROMIUM:-}
if [ -n "$CHROMIUM" ] && [ ! -x "$CHROMIUM" ]; then
  echo "SPARSEPOSE_CHROMIUM=$CHROMIUM is not an executable file"
  CHROMIUM=""
elif [ -z "$CHROMIUM" ]; then
  for c in chromium chromium-browser google-chrome; do
    if command -v "$c" > /dev/null 2>&1; then CHROMIUM=$(command -v "$c"); break; fi
  done
fi
if [ -z "$CHROMIUM" ]; then
  if [ "${SPARSEPOSE_SKIP_BROWSER_TESTS:-0}" = "1" ] && [ "${CI:-}" != "true" ]; then
    echo "SKIP: chromium not found and SPARSEPOSE_SKIP_BROWSER_TESTS=1"
    exit 77
  fi
  echo "FAIL: chromium not found (install it with scripts/deps.sh, i.e. apt-get install chromium; or set" \
       "SPARSEPOSE_CHROMIUM=/path/to/chromium; locally SPARSEPOSE_SKIP_BROWSER_TESTS=1 skips this test, or configure" \
       "with -DSPARSEPOSE_BROWSER_TESTS=OFF)"
  exit 1
fi

status=0
run_case() {  # name, URL fragment ("frame=N&yaw=D&pitch=D&overlay=1", any subset, or ""), expected notice (grep pattern or ""), view arguments...
  local name=$1 fragment=$2 notice=$3
  shift 3
  local html="$OUT/$name.html" log="$OUT/$name.view.log" dom="$OUT/$name.dom.html" profile
  if ! "$TOOL" view "$@" --out "$html" > "$log" 2>&1; then
    echo "FAIL [$name]: sparsepose view failed:"; cat "$log"; status=1; return
  fi
  if [ -n "$notice" ] && ! grep -q "$notice" "$log"; then
    echo "FAIL [$name]: expected the notice '$notice' from sparsepose view:"; cat "$log"; status=1
  fi
  profile=$(mktemp -d "${TMPDIR:-/tmp}/sparsepose_chromium.XXXXXX")
  timeout 120 "$CHROMIUM" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync --disable-extensions \
    --user-data-dir="$profile" --dump-dom "file://$html${fragment:+#$fragment}" > "$dom" 2> "$OUT/$name.chromium.log"
  local rc=$?
  rm -rf "$profile"
  if [ $rc -ne 0 ]; then
    echo "FAIL [$name]: chromium exited with $rc:"; tail -20 "$OUT/$name.chromium.log"; status=1; return
  fi
  local check
  check=$(grep -o '<pre id="selfcheck"[^>]*>[^<]*</pre>' "$dom" | sed 's/&quot;/"/g')
  echo "[$name] $check"
  if [ -z "$check" ]; then echo "FAIL [$name]: no self-check element in the dumped DOM"; status=1; return; fi
  num() { echo "$check" | grep -o "\"$1\":[0-9]*" | head -1 | cut -d: -f2; }
  case "$check" in *'data-status="ok"'*) ;; *) echo "FAIL [$name]: self-check status is not ok (script error?)"; status=1 ;; esac
  case "$check" in *'"errors":[]'*) ;; *) echo "FAIL [$name]: the page reported errors"; status=1 ;; esac
  case "$check" in *'"changed":true'*) ;; *) echo "FAIL [$name]: moving the slider did not change the picture"; status=1 ;; esac
  case "$check" in *'"drag_changed":true'*) ;; *) echo "FAIL [$name]: dragging on the canvas did not change the picture"; status=1 ;; esac
  case "$check" in *'"drag_yaw_deg":60,"drag_pitch_deg":20'*) ;; *) echo "FAIL [$name]: a 120 x 40 px drag did not turn the camera by 60 / 20 degrees"; status=1 ;; esac
  case "$check" in *'"overlay_on":true,"overlay_changed":true'*) ;; *) echo "FAIL [$name]: Overlay did not switch or did not change the picture"; status=1 ;; esac
  case "$check" in *'"view_restored":true'*) ;; *) echo "FAIL [$name]: the view was not restored after the self-check"; status=1 ;; esac
  local want_frame=0
  case "$fragment" in *frame=*) want_frame=$(echo "$fragment" | sed 's/.*frame=\([0-9]*\).*/\1/') ;; esac
  if [ "$(num frame)" != "$want_frame" ]; then echo "FAIL [$name]: the page opened at frame '$(num frame)', expected $want_frame"; status=1; fi
  for k in pred_pixels truth_pixels pred_pixels_1 truth_pixels_1 drag_pred_pixels drag_truth_pixels overlay_pred_pixels overlay_truth_pixels; do
    local v; v=$(num $k)
    if [ -z "$v" ] || [ "$v" -lt 200 ]; then echo "FAIL [$name]: $k = '${v}' (fewer than 200 pixels of that skeleton's colour)"; status=1; fi
  done
}

run_case npz_both "frame=10" "" --pred "$DATA/viewer/predictions.npz" --truth "$DATA/viewer/predictions.npz"
run_case npz_vs_bvh "" "showing the first 50" --pred "$DATA/viewer/predictions.npz" --truth "$DATA/viewer/truth.bvh" \
  --title "prediction file vs BVH"
run_case npz_overlay_orbit "frame=3&yaw=90&pitch=30&overlay=1" "" --pred "$DATA/viewer/predictions.npz" \
  --truth "$DATA/viewer/predictions.npz"

# The user's path: track an AMASS file with the shipped model, view the output against that file.
AMASS="$ROOT/data/amass_smplh/skel__CMU_01_01.npz" MODEL="$ROOT/data/models/demo_tracker.safetensors"
for fmt in bvh jsonl; do
  if ! "$TOOL" track --model "$MODEL" --input "$AMASS" --out "$OUT/track.$fmt" --quiet > "$OUT/track_$fmt.log" 2>&1; then
    echo "FAIL [track_$fmt]: sparsepose track failed:"; cat "$OUT/track_$fmt.log"; status=1
  fi
  run_case "track_$fmt" "" "" --pred "$OUT/track.$fmt" --truth "$AMASS" --title "track ($fmt) vs the AMASS file"
done
err() { sed -n 's/.*mean error \([0-9.]*\) cm.*/\1/p' "$OUT/track_$1.view.log"; }
e_bvh=$(err bvh) e_jsonl=$(err jsonl)
echo "mean error of the tracked CMU 01_01 against its AMASS file: $e_bvh cm (BVH), $e_jsonl cm (pose stream)"
if [ -z "$e_bvh" ] || [ -z "$e_jsonl" ] || ! awk -v a="$e_bvh" -v b="$e_jsonl" 'BEGIN { d = a - b; if (d < 0) d = -d; exit !(d < 0.01 && a < 25) }'; then
  echo "FAIL: the BVH and the pose stream of one track must show the same motion (mean errors within 0.01 cm), below 25 cm"
  status=1
fi
[ $status -eq 0 ] && echo "PASS"
exit $status

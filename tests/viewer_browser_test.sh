#!/usr/bin/env bash
# The HTML viewer in a real headless browser (Debian's chromium; scripts/deps.sh installs it).
#   viewer_browser_test.sh TOOL DATA_DIR OUT_DIR
# For each case it runs `sparsepose view`, loads the page with `chromium --headless --dump-dom` and reads
# the page's self-check (<pre id="selfcheck">, io/html_viewer.hpp): no script error or console.error,
# canvas pixels of both skeleton colours present, and an `input` event on the frame slider changed
# the picture (pixel hash). Exit 0 pass, 1 fail, 77 skipped (only when SPARSEPOSE_SKIP_BROWSER_TESTS=1
# and not in CI; in CI a missing chromium is a failure).
set -u
TOOL=$1 DATA=$2 OUT=$3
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
run_case() {  # name, URL fragment (opening frame N: "frame=N", or ""), expected notice (grep pattern or ""), view arguments...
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
  local want_frame=0
  [ -n "$fragment" ] && want_frame=${fragment#frame=}
  if [ "$(num frame)" != "$want_frame" ]; then echo "FAIL [$name]: the page opened at frame '$(num frame)', expected $want_frame"; status=1; fi
  for k in pred_pixels truth_pixels pred_pixels_1 truth_pixels_1; do
    local v; v=$(num $k)
    if [ -z "$v" ] || [ "$v" -lt 200 ]; then echo "FAIL [$name]: $k = '${v}' (fewer than 200 pixels of that skeleton's colour)"; status=1; fi
  done
}

run_case npz_both "frame=10" "" --pred "$DATA/viewer/predictions.npz" --truth "$DATA/viewer/predictions.npz"
run_case npz_vs_bvh "" "showing the first 50" --pred "$DATA/viewer/predictions.npz" --truth "$DATA/viewer/truth.bvh" \
  --title "prediction file vs BVH"
[ $status -eq 0 ] && echo "PASS"
exit $status

#pragma once
// One self-contained HTML page that plays a predicted and a true skeleton side by side
// (`sparsepose view`, docs/viewer.md). No external file, font or network access: inline CSS, inline
// JavaScript drawing on a <canvas>, the motion embedded as JSON.
//
// Input: a ViewerPair (io/viewer_motion.hpp): positions [frames, J, 3] meters Y up for both sides,
// the shared tree, per-frame errors in cm.
// Page: left panel = prediction in orange rgb(230, 85, 13) (#e6550d), right panel = ground truth in
// blue rgb(49, 130, 189) (#3182bd), bones 5 px wide, joints 4 px dots, grey floor line. Orthographic
// view from the front (+z, the body's forward in the SMPL frame) turned 25 degrees about Y; each
// panel is centred on its root's horizontal position every frame (so walking stays in view), heights
// are kept, one scale for both panels. Controls: play/pause, a frame slider, the frame's time and
// error (mean joint distance, cm); a notice line (frame counts that differed). URL "#frame=N" opens
// at frame N.
// Self-check (what tests/viewer_browser_test.sh reads with chromium --dump-dom): on load the page
// renders, counts the canvas pixels of each skeleton colour, moves the slider (an `input` event) to
// another frame, compares pixel hashes and writes the JSON result into <pre id="selfcheck"> and
// "ok" / "error" into <span id="status">; window.onerror and console.error are recorded there too.
// Positions are written with 4 decimals (0.1 mm).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "../core/error.hpp"
#include "viewer_motion.hpp"

namespace sparsepose::io {

namespace detail {

inline std::string html_escape(const std::string& s) {
    std::string o;
    for (char c : s) {
        switch (c) {
            case '&': o += "&amp;"; break;
            case '<': o += "&lt;"; break;
            case '>': o += "&gt;"; break;
            case '"': o += "&quot;"; break;
            default: o += c;
        }
    }
    return o;
}

inline void append_fixed(std::string& out, const std::vector<double>& v, int decimals) {
    out += '[';
    char buf[48];
    for (size_t i = 0; i < v.size(); ++i) {
        double x = v[i];
        if (std::fabs(x) < 0.5 * std::pow(10.0, -decimals)) x = 0.0;
        std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
        if (i) out += ',';
        out += buf;
    }
    out += ']';
}

inline void replace_all(std::string& s, const std::string& from, const std::string& to) {
    for (size_t p = s.find(from); p != std::string::npos; p = s.find(from, p + to.size())) s.replace(p, from.size(), to);
}

// The page template; @TITLE@, @PRED@, @TRUTH@ (HTML-escaped text) and @DATA@ (JSON) are filled in.
inline const char* viewer_template() {
    return R"HTML(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>@TITLE@</title>
<script>
window.__errors = [];
window.onerror = function (msg, src, line) {
  window.__errors.push(String(msg) + " (line " + line + ")");
  var s = document.getElementById("status");
  if (s) s.textContent = "error";
};
(function () {
  var ce = console.error;
  console.error = function () {
    window.__errors.push(Array.prototype.join.call(arguments, " "));
    ce.apply(console, arguments);
  };
})();
</script>
<style>
body { font-family: sans-serif; margin: 16px; background: #fafafa; color: #222; }
#view { border: 1px solid #ccc; background: #fff; display: block; }
.pred { color: #e6550d; font-weight: bold; }
.truth { color: #3182bd; font-weight: bold; }
#notice { color: #a00; }
#selfcheck { display: none; }
#controls { margin-top: 8px; }
#slider { width: 600px; vertical-align: middle; }
</style>
</head>
<body>
<h1>@TITLE@</h1>
<p><span class="pred">&#9632; prediction</span> @PRED@ &nbsp;&nbsp; <span class="truth">&#9632; ground truth</span> @TRUTH@</p>
<p id="notice"></p>
<canvas id="view" width="960" height="540"></canvas>
<div id="controls"><button id="play">Play</button>
<input id="slider" type="range" min="0" max="0" value="0" step="1">
<span id="info"></span></div>
<p>mean error over all frames: <span id="mean"></span> cm (mean joint distance)</p>
<pre id="selfcheck" data-status="not-run">self-check did not run</pre>
<p>self-check: <span id="status">not-run</span></p>
<script id="motion-data" type="application/json">@DATA@</script>
<script>
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("motion-data").textContent);
  var N = D.frames, J = D.joints, P = D.parents;
  var COLORS = [[230, 85, 13], [49, 130, 189]];
  var canvas = document.getElementById("view");
  var ctx = canvas.getContext("2d", { willReadFrequently: true });
  var W = canvas.width, H = canvas.height;
  var slider = document.getElementById("slider");
  var info = document.getElementById("info");
  var playBtn = document.getElementById("play");
  slider.max = String(N - 1);
  document.getElementById("mean").textContent = D.mean_error_cm.toFixed(2);
  document.getElementById("notice").textContent = D.notice;
  var yaw = 25 * Math.PI / 180, cy = Math.cos(yaw), sy = Math.sin(yaw);
  var sides = [D.pred, D.truth];

  function project(a, f, j) {  // -> [u, y], centred on the root horizontally
    var b = (f * J + j) * 3, r = f * J * 3;
    var x = a[b] - a[r], z = a[b + 2] - a[r + 2];
    return [x * cy - z * sy, a[b + 1]];
  }
  // One scale for the whole sequence and both sides.
  var umax = 0.1, ymin = Infinity, ymax = -Infinity;
  for (var s = 0; s < 2; ++s)
    for (var f = 0; f < N; ++f)
      for (var j = 0; j < J; ++j) {
        var q = project(sides[s], f, j);
        umax = Math.max(umax, Math.abs(q[0]));
        ymin = Math.min(ymin, q[1]);
        ymax = Math.max(ymax, q[1]);
      }
  if (!(ymax > ymin)) { ymin -= 1; ymax += 1; }
  var scale = Math.min(0.85 * (W / 2) / (2 * umax), 0.8 * H / (ymax - ymin));
  var ground = H - 0.08 * H;

  var current = 0;
  function draw(f) {
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, W, H);
    ctx.fillStyle = "#555555";
    ctx.font = "16px sans-serif";
    ctx.fillText("prediction", 12, 24);
    ctx.fillText("ground truth", W / 2 + 12, 24);
    ctx.strokeStyle = "#bbbbbb";
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(W / 2, 0); ctx.lineTo(W / 2, H);
    ctx.moveTo(20, ground + 0.5); ctx.lineTo(W / 2 - 20, ground + 0.5);
    ctx.moveTo(W / 2 + 20, ground + 0.5); ctx.lineTo(W - 20, ground + 0.5);
    ctx.stroke();
    for (var s = 0; s < 2; ++s) {
      var c = COLORS[s], css = "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")";
      var cx = W / 4 + s * W / 2;
      var pts = [];
      for (var j = 0; j < J; ++j) {
        var q = project(sides[s], f, j);
        pts.push([cx + q[0] * scale, ground - (q[1] - ymin) * scale]);
      }
      ctx.strokeStyle = css;
      ctx.fillStyle = css;
      ctx.lineWidth = 5;
      ctx.lineCap = "round";
      ctx.beginPath();
      for (var j2 = 0; j2 < J; ++j2) {
        if (P[j2] < 0) continue;
        ctx.moveTo(pts[P[j2]][0], pts[P[j2]][1]);
        ctx.lineTo(pts[j2][0], pts[j2][1]);
      }
      ctx.stroke();
      for (var j3 = 0; j3 < J; ++j3) {
        ctx.beginPath();
        ctx.arc(pts[j3][0], pts[j3][1], 4, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
  }
  function show(f) {
    current = Math.max(0, Math.min(N - 1, f | 0));
    draw(current);
    slider.value = String(current);
    info.textContent = "frame " + current + " / " + (N - 1) + ", t = " + (current / D.fps).toFixed(3) +
      " s, error " + D.error_cm[current].toFixed(2) + " cm";
  }
  slider.addEventListener("input", function () { show(parseInt(slider.value, 10)); });

  var playing = false, t0 = 0, f0 = 0;
  function tick(ts) {
    if (!playing) return;
    if (!t0) t0 = ts;
    var f = (f0 + Math.floor((ts - t0) / 1000 * D.fps)) % N;
    if (f !== current) show(f);
    window.requestAnimationFrame(tick);
  }
  playBtn.addEventListener("click", function () {
    playing = !playing;
    playBtn.textContent = playing ? "Pause" : "Play";
    if (playing) { t0 = 0; f0 = current; window.requestAnimationFrame(tick); }
  });

  function countColours() {
    var d = ctx.getImageData(0, 0, W, H).data, n = [0, 0];
    for (var i = 0; i < d.length; i += 4)
      for (var s = 0; s < 2; ++s) {
        var c = COLORS[s];
        if (Math.abs(d[i] - c[0]) + Math.abs(d[i + 1] - c[1]) + Math.abs(d[i + 2] - c[2]) < 30) n[s]++;
      }
    return n;
  }
  function pixelHash() {  // FNV-1a over the RGBA bytes
    var d = ctx.getImageData(0, 0, W, H).data, h = 2166136261;
    for (var i = 0; i < d.length; ++i) { h ^= d[i]; h = Math.imul(h, 16777619) >>> 0; }
    return h.toString(16);
  }

  var m = /frame=(\d+)/.exec(window.location.hash || "");
  var start = m ? parseInt(m[1], 10) : 0;
  show(start);

  (function selfcheck() {
    var r = { frames: N, joints: J, frame: current };
    var c0 = countColours();
    r.pred_pixels = c0[0]; r.truth_pixels = c0[1]; r.hash0 = pixelHash();
    var other = N > 1 ? (current + Math.max(1, Math.floor(N / 2))) % N : current;
    var back = current;
    slider.value = String(other);
    slider.dispatchEvent(new Event("input"));
    r.slider_frame = current; r.hash1 = pixelHash();
    var c1 = countColours();
    r.pred_pixels_1 = c1[0]; r.truth_pixels_1 = c1[1];
    r.changed = r.hash0 !== r.hash1;
    slider.value = String(back);
    slider.dispatchEvent(new Event("input"));
    r.errors = window.__errors.slice();
    r.status = (r.errors.length === 0 && r.pred_pixels > 0 && r.truth_pixels > 0) ? "ok" : "error";
    var el = document.getElementById("selfcheck");
    el.textContent = JSON.stringify(r);
    el.setAttribute("data-status", r.status);
    document.getElementById("status").textContent = r.status;
  })();
})();
</script>
</body>
</html>
)HTML";
}

}  // namespace detail

// The page as a string (see the header comment).
inline std::string viewer_html(const ViewerPair& pair, const std::string& title = "sparsepose viewer") {
    if (pair.frames < 1) fail("viewer: no frames to show");
    if (!is_valid_utf8(title)) fail("viewer: the title '", printable(title), "' is not valid UTF-8 text");
    // Paths need not be UTF-8 (Linux file names are bytes): shown with \xHH escapes then.
    auto shown = [](const std::string& s) { return is_valid_utf8(s) ? s : printable(s, 4096); };
    nlohmann::json meta;
    meta["frames"] = pair.frames;
    meta["joints"] = pair.pred.joints();
    meta["parents"] = pair.pred.parents;
    meta["names"] = pair.pred.names;
    meta["fps"] = pair.pred.fps;
    meta["notice"] = pair.notice;
    meta["mean_error_cm"] = pair.mean_error_cm;
    meta["pred_source"] = shown(pair.pred.source);
    meta["truth_source"] = shown(pair.truth.source);
    for (const std::string& n : pair.pred.names)
        if (!is_valid_utf8(n)) fail("viewer: joint name '", printable(n), "' is not valid UTF-8 text");
    std::string data = meta.dump();
    data.pop_back();  // the closing brace
    data += ",\"pred\":";
    detail::append_fixed(data, pair.pred.positions, 4);
    data += ",\"truth\":";
    detail::append_fixed(data, pair.truth.positions, 4);
    data += ",\"error_cm\":";
    detail::append_fixed(data, pair.error_cm, 3);
    data += "}";
    // '<' only occurs inside JSON strings; escaping it keeps "</script>" out of the page.
    detail::replace_all(data, "<", "\\u003c");
    std::string page = detail::viewer_template();
    detail::replace_all(page, "@TITLE@", detail::html_escape(title));
    detail::replace_all(page, "@PRED@", detail::html_escape(shown(pair.pred.source)));
    detail::replace_all(page, "@TRUTH@", detail::html_escape(shown(pair.truth.source)));
    detail::replace_all(page, "@DATA@", data);
    return page;
}

// Writes the page to `path` (via PATH.tmp + rename).
inline void write_viewer_html(const std::string& path, const ViewerPair& pair, const std::string& title = "sparsepose viewer") {
    const std::string page = viewer_html(pair, title);
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        if (!f) fail("viewer: cannot open ", tmp, " for writing");
        f.write(page.data(), static_cast<std::streamsize>(page.size()));
        f.close();
        if (!f) {
            std::remove(tmp.c_str());
            fail("viewer: writing ", tmp, " failed (disk full?)");
        }
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        fail("viewer: cannot rename ", tmp, " to ", path);
    }
}

}  // namespace sparsepose::io

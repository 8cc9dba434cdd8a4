#pragma once
// One self-contained HTML page that plays a predicted and a true skeleton (`sparsepose view`,
// docs/viewer.md). No external file, font or network access: inline CSS, inline JavaScript drawing on a
// <canvas>, the motion embedded as JSON.
//
// Input: a ViewerPair (io/viewer_motion.hpp): positions [frames, J, 3] meters Y up for both sides,
// the shared tree, per-frame errors in cm.
// Page: the prediction in orange rgb(230, 85, 13) (#e6550d), the ground truth in blue rgb(49, 130, 189)
// (#3182bd), bones 5 px wide, joints 4 px dots, a grey floor circle. Two layouts: side by side (left
// panel prediction, right panel truth, each centred on its own root's horizontal position every frame,
// so walking stays in view) and Overlay (one panel, the prediction drawn over the truth, both placed
// relative to the truth's root, so a drift of the prediction shows). Orthographic camera that orbits:
// yaw about the vertical (start 25 degrees from the front, +z being the SMPL body's forward) and pitch
// (start 0, limited to +-80 degrees), changed by dragging on the canvas (pointer events: 0.5 degree per
// pixel) or the Reset view button; one scale for both sides, all frames and every camera angle (the
// largest distance of a joint from the view centre). Controls: play/pause, a frame slider, Overlay, the
// frame's time and error (mean joint distance, cm); a notice line (frame counts that differed). URL
// "#frame=N&yaw=D&pitch=D&overlay=1" (any subset) opens there.
// Self-check (what tests/viewer_browser_test.sh reads with chromium --dump-dom): on load the page
// renders, counts the canvas pixels of each skeleton colour, moves the slider (an `input` event) to
// another frame, drags the camera (pointerdown / pointermove / pointerup on the canvas), switches to
// Overlay and back, compares pixel hashes after each, and writes the JSON result into
// <pre id="selfcheck"> and "ok" / "error" into <span id="status">; window.onerror and console.error are
// recorded there too. The view the page opened with is restored afterwards.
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
#view { cursor: grab; touch-action: none; }
.hint { color: #666; font-size: 90%; }
</style>
</head>
<body>
<h1>@TITLE@</h1>
<p><span class="pred">&#9632; prediction</span> @PRED@ &nbsp;&nbsp; <span class="truth">&#9632; ground truth</span> @TRUTH@</p>
<p id="notice"></p>
<canvas id="view" width="960" height="540"></canvas>
<div id="controls"><button id="play">Play</button>
<input id="slider" type="range" min="0" max="0" value="0" step="1">
<label><input id="overlay" type="checkbox"> Overlay</label>
<button id="resetview">Reset view</button>
<span id="info"></span></div>
<p class="hint">Drag on the picture to turn the camera (left / right: around the body, up / down: from above or below).</p>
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
  var sides = [D.pred, D.truth];
  var DEG = Math.PI / 180;
  var view = { yaw: 25 * DEG, pitch: 0, overlay: false };

  // Joint j of side s at frame f relative to the view centre: horizontally the root of side `anchor`
  // (its own root side by side, the truth's in Overlay), vertically the middle of the motion's heights.
  function rel(s, f, j, anchor) {
    var a = sides[s], r = sides[anchor], b = (f * J + j) * 3, o = f * J * 3;
    return [a[b] - r[o], a[b + 1] - ymid, a[b + 2] - r[o + 2]];
  }
  // Orthographic camera: yaw about +Y, then pitch about the camera's horizontal axis. -> [u, v] (v up).
  function project(p) {
    var cy = Math.cos(view.yaw), sy = Math.sin(view.yaw), cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
    var u = p[0] * cy - p[2] * sy, depth = p[0] * sy + p[2] * cy;
    return [u, p[1] * cp - depth * sp];
  }
  // One scale for all frames, both sides, both layouts and every camera angle: the largest distance of
  // a joint from its view centre (the root in Overlay may be the other side's).
  var ymin = Infinity, ymax = -Infinity;
  for (var s = 0; s < 2; ++s)
    for (var f = 0; f < N; ++f)
      for (var j = 0; j < J; ++j) {
        var y = sides[s][(f * J + j) * 3 + 1];
        ymin = Math.min(ymin, y);
        ymax = Math.max(ymax, y);
      }
  var ymid = 0.5 * (ymin + ymax), radius = 0.1;
  for (var s2 = 0; s2 < 2; ++s2)
    for (var f2 = 0; f2 < N; ++f2)
      for (var j2 = 0; j2 < J; ++j2)
        for (var anchor = 0; anchor < 2; ++anchor) {
          var q = rel(s2, f2, j2, anchor);
          radius = Math.max(radius, Math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]));
        }
  var scale = 0.46 * Math.min(W / 2, H) / radius;

  var current = 0;
  function drawFloor(cx, cyScreen, r) {  // the floor (y = ymin) as a circle of radius r around the root
    ctx.strokeStyle = "#bbbbbb";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (var k = 0; k <= 48; ++k) {
      var a = 2 * Math.PI * k / 48;
      var q = project([r * Math.cos(a), ymin - ymid, r * Math.sin(a)]);
      var x = cx + q[0] * scale, y = cyScreen - q[1] * scale;
      if (k === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    }
    ctx.stroke();
  }
  function drawSkeleton(s, f, anchor, cx, cyScreen) {
    var c = COLORS[s], css = "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")";
    var pts = [];
    for (var j = 0; j < J; ++j) {
      var q = project(rel(s, f, j, anchor));
      pts.push([cx + q[0] * scale, cyScreen - q[1] * scale]);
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
  function draw(f) {
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, W, H);
    ctx.fillStyle = "#555555";
    ctx.font = "16px sans-serif";
    var floorR = 0.5 * radius;
    if (view.overlay) {
      ctx.fillText("prediction over ground truth", 12, 24);
      drawFloor(W / 2, H / 2, floorR);
      drawSkeleton(1, f, 1, W / 2, H / 2);
      drawSkeleton(0, f, 1, W / 2, H / 2);
    } else {
      ctx.fillText("prediction", 12, 24);
      ctx.fillText("ground truth", W / 2 + 12, 24);
      ctx.strokeStyle = "#bbbbbb";
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(W / 2, 0); ctx.lineTo(W / 2, H);
      ctx.stroke();
      for (var s = 0; s < 2; ++s) {
        drawFloor(W / 4 + s * W / 2, H / 2, floorR);
        drawSkeleton(s, f, s, W / 4 + s * W / 2, H / 2);
      }
    }
    ctx.fillStyle = "#555555";
    ctx.fillText("yaw " + Math.round(view.yaw / DEG) + "\u00b0, pitch " + Math.round(view.pitch / DEG) + "\u00b0",
                 12, H - 12);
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

  // The orbit camera: dragging turns it by 0.5 degree per pixel (pitch limited to +-80 degrees).
  var overlayBox = document.getElementById("overlay");
  function setView(yaw, pitch, overlay) {
    view.yaw = yaw;
    view.pitch = Math.max(-80 * DEG, Math.min(80 * DEG, pitch));
    view.overlay = !!overlay;
    overlayBox.checked = view.overlay;
    show(current);
  }
  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, yaw: view.yaw, pitch: view.pitch };
    if (canvas.setPointerCapture && e.pointerId !== undefined) { try { canvas.setPointerCapture(e.pointerId); } catch (err) {} }
    canvas.style.cursor = "grabbing";
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    setView(drag.yaw + 0.5 * DEG * (e.clientX - drag.x), drag.pitch + 0.5 * DEG * (e.clientY - drag.y), view.overlay);
  });
  function endDrag() { drag = null; canvas.style.cursor = "grab"; }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  overlayBox.addEventListener("change", function () { setView(view.yaw, view.pitch, overlayBox.checked); });
  document.getElementById("resetview").addEventListener("click", function () { setView(25 * DEG, 0, view.overlay); });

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

  // "#frame=N&yaw=D&pitch=D&overlay=1", any subset.
  function hashValue(key) {
    var m = new RegExp("(?:^|[#&])" + key + "=(-?[0-9.]+)").exec(window.location.hash || "");
    return m ? parseFloat(m[1]) : null;
  }
  var hashYaw = hashValue("yaw"), hashPitch = hashValue("pitch");
  view.yaw = hashYaw !== null ? hashYaw * DEG : view.yaw;
  view.pitch = hashPitch !== null ? Math.max(-80, Math.min(80, hashPitch)) * DEG : view.pitch;
  view.overlay = hashValue("overlay") === 1;
  overlayBox.checked = view.overlay;
  var start = hashValue("frame");
  show(start !== null ? start : 0);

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
    // A drag of 120 px right and 40 px down on the canvas must turn the camera and change the picture.
    var opened = { yaw: view.yaw, pitch: view.pitch, overlay: view.overlay };
    var before = pixelHash(), box = canvas.getBoundingClientRect();
    var x0 = box.left + box.width / 2, y0 = box.top + box.height / 2;
    function pointer(type, x, y) {
      canvas.dispatchEvent(new PointerEvent(type, { clientX: x, clientY: y, bubbles: true, pointerId: 1, isPrimary: true }));
    }
    pointer("pointerdown", x0, y0);
    pointer("pointermove", x0 + 60, y0 + 20);
    pointer("pointermove", x0 + 120, y0 + 40);
    pointer("pointerup", x0 + 120, y0 + 40);
    r.drag_yaw_deg = Math.round((view.yaw - opened.yaw) / DEG);
    r.drag_pitch_deg = Math.round((view.pitch - opened.pitch) / DEG);
    r.drag_changed = pixelHash() !== before;
    var cd = countColours();
    r.drag_pred_pixels = cd[0]; r.drag_truth_pixels = cd[1];
    setView(opened.yaw, opened.pitch, opened.overlay);
    // Overlay switched on (a click on the checkbox) and off again: both pictures differ.
    before = pixelHash();
    overlayBox.click();
    r.overlay_on = view.overlay !== opened.overlay;
    r.overlay_changed = pixelHash() !== before;
    var co = countColours();
    r.overlay_pred_pixels = view.overlay ? co[0] : c0[0]; r.overlay_truth_pixels = view.overlay ? co[1] : c0[1];
    overlayBox.click();
    r.view_restored = view.overlay === opened.overlay && pixelHash() === before;
    r.errors = window.__errors.slice();
    r.status = (r.errors.length === 0 && r.pred_pixels > 0 && r.truth_pixels > 0 && r.drag_changed &&
                r.overlay_on && r.overlay_changed && r.view_restored) ? "ok" : "error";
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

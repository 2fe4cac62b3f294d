// The web demo in real (headless) Chromium: waits for the first computed frame, checks the
// camera view's pixels, steps a frame by a key, switches a junction preset, plays for a while,
// and fails on any console error or panic. Run by scripts/test-web.sh, which serves the build.
//
// Usage: node app/web/test.mjs URL OUT_DIR   (WEB_TOOLS: where playwright-core is installed)
// Writes OUT_DIR/{first-frame,stepped,straight,right}.png and OUT_DIR/report.json.

import { createRequire } from "node:module";
import { mkdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";

const [url, out] = process.argv.slice(2);
if (!url || !out) {
  console.error("usage: node app/web/test.mjs URL OUT_DIR");
  process.exit(2);
}
const tools = process.env.WEB_TOOLS ?? `${process.env.HOME}/.cache/deepgoal-rs/web-tools`;
const { chromium } = createRequire(`${tools}/`)("playwright-core");
mkdirSync(out, { recursive: true });

// A frame of the demo clip with a junction ahead that has a straight and a right branch.
const FRAME = 40;
// Playback speed: the demo drive has a frame every 0.3 s (the paper's rate), so 4× asks for
// 13.3 frames a second, more than the browser computes: the rate measured is the pipeline's.
const SPEED = 4;
const report = { url, frame: FRAME, speed: SPEED };
const problems = [];
const consoleErrors = [];

function check(ok, what) {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) problems.push(what);
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  // WebGPU offers no adapter here: wgpu falls back to WebGL2 on SwiftShader.
  args: ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
  page.on("console", (m) => {
    if (m.type() === "error" || /panicked/.test(m.text())) consoleErrors.push(m.text());
  });
  page.on("pageerror", (e) => consoleErrors.push(`page error: ${e.message}`));
  // What the page downloads, in bytes: every response's body as served (python's static
  // server sends no gzip; build-web.sh's sizes.txt has the gzipped transfer), counted from the
  // network layer (a preloaded response's body cannot be read back), with how often each file
  // came, so a preload that the app's own fetch does not reuse shows as a second download.
  let transferred = 0;
  const fetchedFiles = {};
  page.on("requestfinished", async (request) => {
    try {
      transferred += (await request.sizes()).responseBodySize;
      const path = new URL(request.url()).pathname;
      fetchedFiles[path] = (fetchedFiles[path] ?? 0) + 1;
    } catch {
      // A request the page went away from.
    }
  });

  const data = (key) => page.evaluate((k) => document.body.dataset[k] ?? null, key);
  const waitFor = async (what, predicate, timeoutMs) => {
    const t0 = Date.now();
    for (;;) {
      const state = await page.evaluate(() => ({ ...document.body.dataset }));
      if (state.state === "failed") throw new Error(`the page failed while waiting for ${what}: ${state.error}`);
      if (predicate(state)) return state;
      if (Date.now() - t0 > timeoutMs) throw new Error(`timed out waiting for ${what}: ${JSON.stringify(state)}`);
      await page.waitForTimeout(100);
    }
  };

  // Pixel statistics of a screenshot inside the camera image, decoded by the browser itself.
  const cameraStats = async (png, other) => {
    const rect = (await data("cameraRect")).split(",").map(Number);
    return page.evaluate(
      async ({ b64, otherB64, rect }) => {
        const decode = async (data) => {
          const img = new Image();
          img.src = `data:image/png;base64,${data}`;
          await img.decode();
          const c = new OffscreenCanvas(img.width, img.height);
          const g = c.getContext("2d");
          g.drawImage(img, 0, 0);
          return g.getImageData(0, 0, img.width, img.height);
        };
        const a = await decode(b64);
        const b = otherB64 ? await decode(otherB64) : null;
        const [x0, y0, w, h] = rect;
        // Overlay tints: prediction green, demonstration red, intersection blue (translucent).
        const tinted = (d, i) => {
          const [r, g, bl] = [d.data[i], d.data[i + 1], d.data[i + 2]];
          // Saturated blue or green; the simulated sky is a paler blue (b − r ≈ 60).
          return (bl > r + 80 && bl > g + 50) || (g > r + 50 && g > bl + 50);
        };
        const region = (fx0, fy0, fx1, fy1) => {
          let n = 0, tint = 0, sum = 0, sum2 = 0, changed = 0, tintChanged = 0;
          for (let y = Math.floor(y0 + fy0 * h); y < y0 + fy1 * h; y++) {
            for (let x = Math.floor(x0 + fx0 * w); x < x0 + fx1 * w; x++) {
              const i = 4 * (y * a.width + x);
              const lum = (a.data[i] + a.data[i + 1] + a.data[i + 2]) / 3;
              n++;
              sum += lum;
              sum2 += lum * lum;
              if (tinted(a, i)) tint++;
              if (b) {
                const diff = Math.abs(a.data[i] - b.data[i]) + Math.abs(a.data[i + 1] - b.data[i + 1]) +
                  Math.abs(a.data[i + 2] - b.data[i + 2]);
                if (diff > 30) changed++;
                if (tinted(a, i) !== tinted(b, i)) tintChanged++;
              }
            }
          }
          const mean = sum / n;
          return { n, tinted: tint / n, std: Math.sqrt(sum2 / n - mean * mean), changed: changed / n, tintChanged };
        };
        return {
          // The road just ahead (bottom middle) and the sky (top middle, clear of the insets).
          road: region(0.35, 0.7, 0.65, 0.97),
          sky: region(0.4, 0.03, 0.6, 0.2),
          whole: region(0, 0, 1, 1),
        };
      },
      { b64: png.toString("base64"), otherB64: other ? other.toString("base64") : null, rect },
    );
  };
  const shot = async (name) => {
    const png = await page.screenshot();
    writeFileSync(join(out, `${name}.png`), png);
    return png;
  };
  // A few rendered UI frames after a result, so the texture shown is the new one.
  const settle = () => page.waitForTimeout(500);

  const t0 = Date.now();
  await page.goto(`${url}/?frame=${FRAME}&speed=${SPEED}`);
  let state = await waitFor("the first frame", (s) => s.shownFrame === String(FRAME) && s.cameraRect, 240_000);
  report.time_to_first_frame_s = (Date.now() - t0) / 1000;
  report.downloaded_mb = transferred / 1e6;
  report.fetched_files = { ...fetchedFiles };
  const twice = Object.entries(fetchedFiles).filter(([, n]) => n > 1).map(([f]) => f);
  check(twice.length === 0, `every file downloaded once${twice.length ? ` (twice: ${twice.join(", ")})` : ""}`);
  // Where the first frame's time went, page time: the files fetched, the drive, map and
  // models prepared (the pipeline made), the first result shown.
  report.started_ms_in_page = Number(state.startedMs);
  report.fetched_ms_in_page = Number(state.fetchedMs);
  report.ready_ms_in_page = Number(state.readyMs);
  report.first_frame_ms_in_page = Number(state.firstFrameMs);
  report.inference_ms_first = Number(state.inferenceMs);
  // The junction probe follows a branch per UI frame: left (no road), straight, right.
  state = await waitFor("the junction probe", (s) => Number(s.probe) >= 3, 60_000);
  report.probe_done_s = (Date.now() - t0) / 1000;
  await settle();
  const first = await shot("first-frame");
  const s1 = await cameraStats(first);
  report.first = s1;
  check(s1.whole.std > 15, `the camera view shows an image (luminance std ${s1.whole.std.toFixed(1)})`);
  check(s1.road.tinted > 0.2, `the intention overlay covers the road ahead (${(100 * s1.road.tinted).toFixed(1)} % tinted)`);
  check(s1.sky.tinted < 0.02, `no overlay in the sky (${(100 * s1.sky.tinted).toFixed(1)} % tinted)`);

  // One frame forward by a key press.
  await page.focus("#deepgoal_canvas");
  await page.keyboard.press("ArrowRight");
  state = await waitFor("the next frame", (s) => s.shownFrame === String(FRAME + 1), 60_000);
  await settle();
  const stepped = await shot("stepped");
  const s2 = await cameraStats(stepped, first);
  check(s2.whole.changed > 0.05, `stepping a frame changes the camera image (${(100 * s2.whole.changed).toFixed(1)} % of pixels)`);

  // Junction presets: straight (2) then right (3); the intention must follow.
  await page.keyboard.press("Digit2");
  state = await waitFor("the straight preset", (s) => s.shownRoute === "fake route: straight", 60_000);
  await settle();
  const straight = await shot("straight");
  const straightPixels = Number(state.intentionPixels);
  await page.keyboard.press("Digit3");
  state = await waitFor("the right preset", (s) => s.shownRoute === "fake route: right", 60_000);
  await settle();
  const right = await shot("right");
  const rightPixels = Number(state.intentionPixels);
  const s3 = await cameraStats(right, straight);
  report.presets = { straight_intention_pixels: straightPixels, right_intention_pixels: rightPixels, overlay_pixels_changed: s3.whole.tintChanged };
  check(s3.whole.changed < 0.5, "switching the route keeps the camera image (same frame)");
  check(s3.whole.tintChanged > 2000, `switching straight → right changes the intention overlay (${s3.whole.tintChanged} pixels)`);

  // Back to the recorded route and play: inference rate in this browser.
  await page.keyboard.press("Digit0");
  await page.keyboard.press("Space");
  const playing = await waitFor("playback", (s) => s.playing === "1", 10_000);
  const r0 = Number(playing.results);
  const u0 = Number(playing.uiFrames);
  const p0 = Date.now();
  // Sampled through the run: how many of the shown frames carried the junction probe.
  let probed = 0, samples = 0;
  const uiFrames = [];
  // Until the clip's end stops playback, or 15 s: the rate counts the time played.
  let p1 = p0;
  while (Date.now() - p0 < 15_000) {
    await page.waitForTimeout(250);
    const s = await page.evaluate(() => ({ ...document.body.dataset }));
    if (s.playing !== "1") break;
    p1 = Date.now();
    state = s;
    samples++;
    if (Number(s.probe) > 0) probed++;
    uiFrames.push(Number(s.uiFrameMs));
  }
  uiFrames.sort((a, b) => a - b);
  report.ui_frame_ms_playing_p50 = uiFrames.length ? uiFrames[Math.floor(uiFrames.length / 2)] : null;
  report.played_s = (p1 - p0) / 1000;
  report.inference_hz_playing = (Number(state.results) - r0) / Math.max(0.25, report.played_s);
  report.ui_frames_per_result_playing = (Number(state.uiFrames) - u0) / Math.max(1, Number(state.results) - r0);
  report.probe_share_playing = samples ? probed / samples : 0;
  report.inference_ms_playing = Number(state.inferenceMs);
  check(Number(state.results) > r0, `playing computes new frames (${report.inference_hz_playing.toFixed(2)} Hz)`);
  await shot("web-demo");
} catch (e) {
  problems.push(String(e));
  console.log(`FAIL ${e}`);
} finally {
  await browser.close();
}

const panics = consoleErrors.filter((m) => /panic/i.test(m));
report.console_errors = consoleErrors;
check(consoleErrors.length === 0, `no console errors (${consoleErrors.length}${panics.length ? `, ${panics.length} panics` : ""})`);
report.problems = problems;
writeFileSync(join(out, "report.json"), JSON.stringify(report, null, 2));
console.log(JSON.stringify({
  time_to_first_frame_s: report.time_to_first_frame_s,
  started_ms_in_page: report.started_ms_in_page,
  fetched_ms_in_page: report.fetched_ms_in_page,
  ready_ms_in_page: report.ready_ms_in_page,
  first_frame_ms_in_page: report.first_frame_ms_in_page,
  inference_hz_playing: report.inference_hz_playing,
  played_s: report.played_s,
  probe_share_playing: report.probe_share_playing,
  ui_frame_ms_playing_p50: report.ui_frame_ms_playing_p50,
  ui_frames_per_result_playing: report.ui_frames_per_result_playing,
  downloaded_mb: report.downloaded_mb,
}));
process.exit(problems.length ? 1 : 0);

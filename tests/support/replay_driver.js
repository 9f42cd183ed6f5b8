// Drives replay.html as a person would, in the browser test: keys, the
// time bar, a narrower window, loop playback. Appended to a copy of the
// page by tests/replay_browser.rs; the results go into the element pre#driver
// for --dump-dom.
(function () {
  "use strict";
  const out = {};
  const pre = document.createElement("pre");
  pre.id = "driver";
  document.body.appendChild(pre);
  const R = window.replay;
  const wait = ms => new Promise(r => setTimeout(r, ms));
  const key = (k, shift) =>
    document.dispatchEvent(new KeyboardEvent("keydown", { key: k, shiftKey: !!shift, bubbles: true }));
  const canvas = document.getElementById("view");
  const slider = document.getElementById("slider");
  async function run() {
    out.start = R.state();
    out.time = document.getElementById("time").textContent;
    out.dt = R.dt;
    out.t1 = R.t1;
    out.dpr = window.devicePixelRatio;
    out.backing = [canvas.width, canvas.height];
    out.css = [canvas.clientWidth, canvas.clientHeight];
    out.ticks = document.querySelectorAll("#ticks span").length;
    out.legend = document.querySelectorAll("#legend .entry").length;
    key("ArrowRight");
    out.right = R.state();
    key("ArrowLeft", true);
    out.shiftLeft = R.state();
    slider.value = "1.2";
    slider.dispatchEvent(new Event("input", { bubbles: true }));
    out.scrub = R.state();
    // A narrower window, as a person makes one: the stage narrows and the
    // window says it resized. (The page also watches the stage with a
    // ResizeObserver, but headless Chromium under a virtual-time budget
    // delivers its callbacks only when it happens to render a frame, which
    // on a loaded machine it may not do within the test.)
    document.getElementById("stage").style.width = "640px";
    window.dispatchEvent(new Event("resize"));
    for (let k = 0; k < 50 && canvas.clientWidth !== 640; k++) await wait(20);
    out.resized = [canvas.width, canvas.height, canvas.clientWidth];
    // Headless Chromium paints no frames under a virtual-time budget, so
    // animation frames come from a 60 Hz timer here.
    window.requestAnimationFrame = cb => setTimeout(() => cb(performance.now()), 16);
    document.getElementById("loop").checked = true;
    slider.value = String(R.t1 - 0.05);
    slider.dispatchEvent(new Event("input", { bubbles: true }));
    document.getElementById("play").click();
    await wait(500);
    out.looped = R.state();
    document.getElementById("play").click();
    out.paused = R.state();
    out.errors = window.replayErrors.slice();
  }
  run()
    .catch(e => { out.failure = String(e && e.stack || e); })
    .finally(() => { pre.textContent = JSON.stringify(out); });
})();

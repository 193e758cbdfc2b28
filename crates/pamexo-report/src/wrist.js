// The moving wrist and the figures' cursors. DATA (written by pamexo): t (s), and per DOF its
// angle (deg), permitted range (deg or null) and muscles: pressure (bar abs), valve state
// (-1 exhaust, 0 block, 1 charge), contraction (percent, or null) and side (+1: pulls towards
// positive angles: extension, ulnar deviation).
window.__errors = [];
window.addEventListener("error", (e) => {
  window.__errors.push(String(e.message));
  document.body.dataset.errors = window.__errors.join(" | ");
});

const drawWrist = makeWrist(document.getElementById("views"), DATA.dofs,
  Math.max(...DATA.dofs.flatMap((d) => d.muscles.flatMap((m) => m.p.filter((x) => x !== null)))));

const scrub = document.getElementById("scrub"), clock = document.getElementById("clock");
scrub.max = DATA.t.length - 1;
let frame = 0, playing = false, last = null;

function show(k) {
  frame = Math.max(0, Math.min(DATA.t.length - 1, k));
  const t = DATA.t[frame];
  drawWrist(DATA.dofs.map((dof) => ({
    deg: dof.angle[frame] ?? 0,
    muscles: dof.muscles.map((m) => ({ p: m.p[frame], valve: m.valve[frame], contraction: m.contraction ? m.contraction[frame] : null })),
  })));
  scrub.value = frame;
  clock.textContent = `t = ${t.toFixed(3)} s`;
  for (const f of document.querySelectorAll(".fig")) placeCursor(f, t);
}

function placeCursor(f, t) {
  const d = f.dataset, c = f.querySelector(".cursor");
  const x0 = +d.x0, x1 = +d.x1, px = +d.px0 + (t - x0) / (x1 - x0) * (+d.px1 - +d.px0);
  c.style.left = `${px / d.w * 100}%`;
  c.style.top = `${+d.py0 / d.h * 100}%`;
  c.style.height = `${(+d.py1 - +d.py0) / d.h * 100}%`;
}

function frameAt(t) {
  let k = 0;
  while (k + 1 < DATA.t.length && DATA.t[k + 1] <= t) k++;
  return k;
}

function tick(now) {
  if (!playing) return;
  if (last !== null) {
    const speed = +document.getElementById("speed").value;
    const t = DATA.t[frame] + (now - last) / 1000 * speed;
    if (t >= DATA.t[DATA.t.length - 1]) { show(DATA.t.length - 1); setPlaying(false); return; }
    show(frameAt(t));
  }
  last = now;
  requestAnimationFrame(tick);
}

function setPlaying(on) {
  playing = on;
  last = null;
  document.getElementById("play").textContent = on ? "pause" : "play";
  if (on) {
    if (frame >= DATA.t.length - 1) show(0);
    requestAnimationFrame(tick);
  }
}

document.getElementById("play").addEventListener("click", () => setPlaying(!playing));
scrub.addEventListener("input", () => { setPlaying(false); show(+scrub.value); });
for (const f of document.querySelectorAll(".fig")) {
  f.querySelector(".plot").addEventListener("click", (e) => {
    const r = e.currentTarget.getBoundingClientRect(), d = f.dataset;
    const px = (e.clientX - r.left) / r.width * +d.w;
    const t = +d.x0 + (px - +d.px0) / (+d.px1 - +d.px0) * (+d.x1 - +d.x0);
    setPlaying(false);
    show(frameAt(t));
  });
}

function fromHash() {
  const m = /t=([^&]+)/.exec(location.hash);
  if (!m) return 0;
  return m[1] === "end" ? DATA.t.length - 1 : frameAt(parseFloat(m[1]));
}
window.addEventListener("hashchange", () => show(fromHash()));
show(fromHash());
// `#...&only=wrist`: the views alone (for a picture of the wrist)
if (/only=wrist/.test(location.hash)) {
  for (const e of document.body.children) if (e.id !== "wrist") e.style.display = "none";
  for (const e of document.getElementById("wrist").children) if (e.id !== "views") e.style.display = "none";
}
const broken = [...document.images].filter((i) => !i.complete || i.naturalWidth === 0).length;
document.body.dataset.images = broken ? `broken: ${broken}` : "ok";
document.body.dataset.ready = "1";

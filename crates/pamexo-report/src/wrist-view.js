// The moving wrist's views, shared by the report pages (replayed from a trace) and the
// therapist's console (live). makeWrist(host, dofs, pHi) builds one view per DOF in `host`
// (dofs: name, range [lo, hi] deg or null, muscles: name and side, +1 pulling towards positive
// angles) and returns draw(states): per DOF {deg, muscles: [{p (bar abs), valve (-1 exhaust,
// 0 block, 1 charge), contraction (percent or null)}]}.
"use strict";
const NS = "http://www.w3.org/2000/svg";
const W = 380, H = 300, PX = 190, PY = 150; // view size and the joint's pivot, px
const FOREARM = 150, HAND = 120;             // segment lengths, px
const P_LO = 1.0;
let P_HI = 7.0; // set by makeWrist from the data
const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
const VALVE = { "1": ["charge", "#2ca02c"], "0": ["block", "#8c8c8c"], "-1": ["exhaust", "#ff7f0e"] };
const VIEW_NAMES = { fe: "flexion (−) / extension (+), seen from the side", ru: "radial (−) / ulnar (+) deviation, seen from above" };

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function colour(p) {
  if (p === null || p === undefined) return "#cccccc";
  const f = Math.min(1, Math.max(0, (p - P_LO) / (P_HI - P_LO))) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(f)), g = f - i;
  const c = VIRIDIS[i].map((a, k) => Math.round(a + g * (VIRIDIS[i + 1][k] - a)));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

// A point of the hand (local x along it, y across it) at angle `deg`: positive angles turn
// the hand up (towards the +side muscles), so the screen rotation is -deg.
function onHand(x, y, deg) {
  const a = -deg * Math.PI / 180;
  return [PX + x * Math.cos(a) - y * Math.sin(a), PY + x * Math.sin(a) + y * Math.cos(a)];
}

function wedge(lo, hi, r) {
  const [x0, y0] = onHand(r, 0, lo), [x1, y1] = onHand(r, 0, hi);
  const large = Math.abs(hi - lo) > 180 ? 1 : 0;
  return `M${PX},${PY} L${x0},${y0} A${r},${r} 0 ${large} 0 ${x1},${y1} Z`;
}

function buildView(dof) {
  const svg = el("svg", { width: W, height: H, viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": `wrist: ${dof.name}` });
  el("text", { x: 10, y: 20, "font-size": 13 }, svg).textContent = VIEW_NAMES[dof.name] || `DOF ${dof.name}`;
  if (dof.range) {
    el("path", { d: wedge(dof.range[0], dof.range[1], HAND + 25), fill: "#2ca02c", "fill-opacity": 0.12, stroke: "#2ca02c", "stroke-opacity": 0.6 }, svg);
    el("text", { x: 10, y: H - 12, "font-size": 12, fill: "#2c7c2c" }, svg).textContent =
      `permitted ${dof.range[0].toFixed(0)} to ${dof.range[1].toFixed(0)} deg`;
  }
  el("rect", { x: PX - FOREARM, y: PY - 22, width: FOREARM, height: 44, rx: 18, fill: "#e8d5c4", stroke: "#8a6d57" }, svg);
  const parts = { svg, muscles: [] };
  for (const m of dof.muscles) {
    const body = el("path", { stroke: "#333", "stroke-width": 1 }, svg);
    const label = el("text", { "font-size": 12 }, svg);
    parts.muscles.push({ m, body, label });
  }
  parts.hand = el("path", { id: `hand-${dof.name}`, fill: "#f0dcc8", stroke: "#8a6d57", "stroke-width": 1.5 }, svg);
  el("circle", { cx: PX, cy: PY, r: 6, fill: "#555" }, svg);
  parts.angle = el("text", { x: W - 10, y: 40, "font-size": 14, "text-anchor": "end" }, svg);
  return parts;
}

function handPath(deg) {
  const pts = [[4, -20], [HAND - 30, -24], [HAND, -12], [HAND, 12], [HAND - 30, 24], [4, 20]].map(([x, y]) => onHand(x, y, deg));
  return "M" + pts.map((p) => p.join(",")).join(" L") + " Z";
}

// A muscle from its origin on the forearm to its insertion on the hand: an ellipse along that
// line whose length follows the joint and whose thickness follows the contraction.
function musclePath(side, deg, contraction) {
  const off = -side * 30;               // +side above the joint (smaller y on screen)
  const o = [PX - FOREARM + 25, PY + off];
  const ins = onHand(55, off * 0.8, deg);
  const [cx, cy] = [(o[0] + ins[0]) / 2, (o[1] + ins[1]) / 2];
  const len = Math.hypot(ins[0] - o[0], ins[1] - o[1]);
  const rest = Math.hypot(PX + 55 - o[0], off * 0.2);
  const eps = contraction !== null && contraction !== undefined ? contraction / 100 : Math.max(0, 0.1 + (rest - len) / rest);
  const rx = len / 2, ry = Math.max(4, 5 + 60 * eps);
  const a = Math.atan2(ins[1] - o[1], ins[0] - o[0]) * 180 / Math.PI;
  return { d: `M${cx - rx},${cy} a${rx},${ry} 0 1,0 ${2 * rx},0 a${rx},${ry} 0 1,0 ${-2 * rx},0`, transform: `rotate(${a} ${cx} ${cy})`, at: ins };
}

function colourBar() {
  const svg = el("svg", { width: 90, height: H, viewBox: `0 0 90 ${H}`, role: "img", "aria-label": "pressure scale" });
  el("text", { x: 5, y: 20, "font-size": 12 }, svg).textContent = "bar abs";
  for (let i = 0; i < 50; i++) {
    const p = P_HI - (P_HI - P_LO) * i / 49;
    el("rect", { x: 10, y: 30 + i * 5, width: 22, height: 5.5, fill: colour(p) }, svg);
  }
  for (const p of [P_HI, (P_HI + P_LO) / 2, P_LO]) {
    el("text", { x: 38, y: 34 + (P_HI - p) / (P_HI - P_LO) * 245, "font-size": 12 }, svg).textContent = p.toFixed(1);
  }
  return svg;
}


function makeWrist(host, dofs, pHi) {
  P_HI = Math.max(7.0, pHi || 0);
  const views = dofs.map(buildView);
  views.forEach((v) => host.appendChild(v.svg));
  host.appendChild(colourBar());
  return function draw(states) {
    states.forEach((s, j) => {
      const v = views[j];
      if (!v) return;
      const deg = Number.isFinite(s.deg) ? s.deg : 0;
      v.hand.setAttribute("d", handPath(deg));
      v.angle.textContent = `${dofs[j].name} ${deg.toFixed(2)} deg`;
      v.muscles.forEach(({ m, body, label }, i) => {
        const ms = s.muscles[i] || {};
        const shape = musclePath(m.side, deg, ms.contraction ?? null);
        body.setAttribute("d", shape.d);
        body.setAttribute("transform", shape.transform);
        body.setAttribute("fill", colour(ms.p));
        const [name, c] = VALVE[String(ms.valve)] || ["", "#000"];
        label.setAttribute("x", 12);
        label.setAttribute("y", m.side > 0 ? 48 : H - 34);
        label.setAttribute("fill", c);
        const p = ms.p;
        label.textContent = `${m.name}: ${p === null || p === undefined ? "?" : p.toFixed(2)} bar, ${name}`;
      });
    });
  };
}

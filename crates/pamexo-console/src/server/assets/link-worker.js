// The console's link to the server, in its own thread (a dedicated Worker): the WebSocket and
// the operator's heartbeat live here, so that drawing the charts on the page's thread never
// delays a heartbeat. The page tells this thread that it is alive every 100 ms; when it has
// not for ALIVE_MS (the page froze), the heartbeat stops and the server trips the session
// (operator_lost), as it must: a frozen page can show nothing and stop nothing.
"use strict";

const HEARTBEAT_MS = 100;
let ws = null;
let url = null;
let operator = false;
let aliveAt = 0;
let aliveMs = 350;
// the gaps between the heartbeats sent (ms), for the console's bench (`{op: "stats"}`)
let gaps = [];
let lastBeat = null;

function open() {
  ws = new WebSocket(url);
  ws.onopen = () => postMessage({ ev: "open" });
  ws.onclose = () => {
    operator = false;
    postMessage({ ev: "close" });
    setTimeout(open, 1000);
  };
  ws.onmessage = (m) => {
    // the role is read here too: only the operator's page sends heartbeats
    if (m.data.includes('"type":"role"')) {
      try { operator = JSON.parse(m.data).role === "operator"; } catch (_) { /* not JSON */ }
    }
    postMessage({ ev: "message", data: m.data });
  };
}

onmessage = (e) => {
  const m = e.data;
  if (m.op === "connect") { url = m.url; aliveAt = performance.now(); open(); }
  else if (m.op === "alive") { aliveAt = performance.now(); if (m.aliveMs) aliveMs = m.aliveMs; }
  else if (m.op === "send" && ws && ws.readyState === 1) ws.send(JSON.stringify(m.msg));
  else if (m.op === "stats") { postMessage({ ev: "stats", gaps }); gaps = []; lastBeat = null; }
};

setInterval(() => {
  if (operator && ws && ws.readyState === 1 && performance.now() - aliveAt < aliveMs) {
    ws.send('{"type":"heartbeat"}');
    const now = performance.now();
    if (lastBeat !== null && gaps.length < 100000) gaps.push(now - lastBeat);
    lastBeat = now;
  } else {
    lastBeat = null;
  }
}, HEARTBEAT_MS);

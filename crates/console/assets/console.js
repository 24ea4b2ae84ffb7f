// The MPL supervisor console's page: draws the newest frame the console streams, and sends
// the person's presses (POST /api/press) and, in lockstep, the period's "send" (POST /api/send).
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const BEHAVIOURS = [
  { id: "inner_distance", label: "inner distance", unit: "m", less: "a", more: "q" },
  { id: "height", label: "height", unit: "m", less: "s", more: "w" },
  { id: "speed", label: "speed", unit: "m/s", less: "d", more: "e" },
  { id: "safety_distance", label: "safety distance", unit: "m", less: "f", more: "r" },
];
let page = null, site = null, last = null, status = null, socket = null;
// Latency of each answer sent with Enter (read by `mpl bench console`), ms from the key to the
// instruction published, to the learner's Ĥ updated (as the console saw it), to that Ĥ shown.
window.mplLatency = [];
let answering = null;
const $ = (id) => document.getElementById(id);

function buildRows() {
  const body = document.querySelector("#behaviours tbody");
  for (const b of BEHAVIOURS) {
    const tr = document.createElement("tr");
    tr.id = "b-" + b.id;
    tr.innerHTML =
      `<td>${b.label}</td><td class="h-hat">–</td><td class="r">–</td>` +
      `<td class="bar"><div class="track"><span class="h">◆</span><span class="r"></span></div></td>` +
      `<td><button class="less" title="key ${b.less.toUpperCase()}">less <kbd>${b.less.toUpperCase()}</kbd></button></td>` +
      `<td><button class="more" title="key ${b.more.toUpperCase()}">more <kbd>${b.more.toUpperCase()}</kbd></button></td>` +
      `<td class="send">0</td>`;
    tr.querySelector(".less").onclick = () => press(b.id, "less");
    tr.querySelector(".more").onclick = () => press(b.id, "more");
    body.appendChild(tr);
  }
}

// POSTs go out one after another, in the order of the keys (a press before the send).
let queue = Promise.resolve();
function post(path, body) {
  const next = queue.then(() => postNow(path, body));
  queue = next.catch(() => {});
  return next;
}

async function postNow(path, body) {
  const r = await fetch(`${path}?token=${encodeURIComponent(token)}`, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  const answer = await r.json().catch(() => ({}));
  if (!r.ok) console.warn(path, r.status, answer.error);
  return answer;
}

async function press(behaviour, direction) {
  if (page === null) return;
  const a = await post("/api/press", { page, behaviour, direction });
  if (a.pending && status) { status.pending = a.pending; showPending(); }
}

async function sendAnswer() {
  if (page === null || !status || status.waiting === null) return;
  await post("/api/send", { page, period: status.waiting });
}

document.addEventListener("keydown", (e) => {
  if (e.repeat || e.ctrlKey || e.metaKey || e.altKey) return;
  const k = e.key.toLowerCase();
  if (k === "enter") {
    answering = { t0: Date.now(), updates: last ? last.updates : null };
    sendAnswer();
    e.preventDefault();
    return;
  }
  for (const b of BEHAVIOURS) {
    if (k === b.less) press(b.id, "less");
    if (k === b.more) press(b.id, "more");
  }
});

function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${proto}://${location.host}/ws?token=${encodeURIComponent(token)}`);
  socket.onopen = () => { $("link").textContent = "online"; $("link").className = "link online"; };
  socket.onclose = () => {
    $("link").textContent = "offline: reconnecting"; $("link").className = "link";
    page = null;
    setTimeout(connect, 1000);
  };
  socket.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") page = m.page;
    else if (m.type === "site") { site = m.site; }
    else if (m.type === "frame") { status = m.console; if (m.team) last = m.team; render(); }
  };
}

const fmt = (x, d = 2) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

function showPending() {
  const rows = document.querySelectorAll("#behaviours tbody tr");
  rows.forEach((tr, i) => {
    const v = status.pending[i];
    const cell = tr.querySelector(".send");
    cell.textContent = v > 0 ? "+1 more" : v < 0 ? "−1 less" : "0";
    cell.className = "send" + (v > 0 ? " plus" : v < 0 ? " minus" : "");
    cell.dataset.value = v;
    tr.querySelector(".less").classList.toggle("on", v < 0);
    tr.querySelector(".more").classList.toggle("on", v > 0);
  });
}

function render() {
  if (!status) return;
  const me = page !== null && status.instructor === page;
  const role = $("role");
  role.textContent = me ? "you instruct" : `watching: another page instructs (${status.pages} open)`;
  role.className = "role " + (me ? "instructing" : "watching");
  role.dataset.role = me ? "instructor" : "watcher";
  document.querySelectorAll("#behaviours button").forEach((b) => (b.disabled = !me));
  showPending();
  const waiting = $("waiting");
  waiting.hidden = status.waiting === null;
  $("period").dataset.waiting = status.waiting === null ? "" : status.waiting;
  $("period").dataset.mode = status.mode;
  if (!last) return;
  const f = last;
  $("tick").textContent = f.tick;
  $("tick").dataset.value = f.tick;
  $("updates").textContent = f.updates === null ? "no learner" : f.updates;
  $("updates").dataset.value = f.updates === null ? "" : f.updates;
  $("targets").textContent = site ? `${popcount(f.visited)} / ${site.targets.length} visited` : "–";
  $("period-index").textContent = f.period.index;
  $("period").dataset.index = f.period.index;
  $("period").dataset.ticksLeft = f.period.ticks_left;
  $("countdown").textContent = status.waiting !== null ? "now (waiting)" :
    `${fmt(f.period.seconds_left, 1)} s (${f.period.ticks_left} ticks)`;
  const rows = document.querySelectorAll("#behaviours tbody tr");
  rows.forEach((tr, i) => {
    const b = f.behaviours[i], u = BEHAVIOURS[i].unit;
    tr.querySelector(".h-hat").textContent = `${fmt(b.h_hat_physical)} ${u} (${fmt(b.h_hat)})`;
    tr.querySelector(".r").textContent = `${fmt(b.r_physical)} / ${fmt(b.r_period_physical)} ${u} (${fmt(b.r_period)})`;
    tr.dataset.hHat = b.h_hat; tr.dataset.r = b.r; tr.dataset.rPeriod = b.r_period;
    tr.querySelector(".track .h").style.left = `${100 * clamp01(b.h_hat)}%`;
    tr.querySelector(".track .r").style.left = `${100 * clamp01(b.r_period)}%`;
  });
  const sit = $("situation");
  sit.textContent = (f.near_obstacle ? "near an obstacle (safety distance is judged)" : "in the open (safety distance is not judged)") +
    `; features I: ${f.features.map((x) => fmt(x, 2)).join(" ")}`;
  sit.dataset.features = JSON.stringify(f.features);
  sit.dataset.nearObstacle = f.near_obstacle;
  $("interventions").textContent = f.interventions;
  $("steps").textContent = f.instruction_steps;
  const log = $("log");
  log.innerHTML = "";
  for (const e of f.log.slice().reverse()) {
    const li = document.createElement("li");
    li.textContent = `period ${e.period} (tick ${e.tick}): ` + e.ins.map((v, i) => v ? `${BEHAVIOURS[i].label} ${v > 0 ? "more" : "less"}` : null).filter(Boolean).join(", ");
    log.appendChild(li);
  }
  draw(f);
  measure(f);
}

function measure(f) {
  const a = answering;
  if (!a || f.updates === null || a.updates === null || f.updates <= a.updates) return;
  if (f.answered_unix_ms === null || f.answered_unix_ms < a.t0 || f.updated_unix_ms === null) return;
  answering = null;
  // Shown: the frame's values are in the page and the browser is about to paint them.
  requestAnimationFrame(() => window.mplLatency.push({
    published: f.answered_unix_ms - a.t0,
    updated: f.updated_unix_ms - a.t0,
    shown: Date.now() - a.t0,
  }));
}

function tickAge() {
  if (last) {
    const age = Math.max(0, Date.now() - last.taken_unix_ms);
    $("age").textContent = age < 10000 ? `${age.toFixed(0)} ms` : `${(age / 1000).toFixed(0)} s`;
    $("age").dataset.ms = age.toFixed(0);
  }
  requestAnimationFrame(tickAge);
}

const clamp01 = (x) => Math.min(1, Math.max(0, x));
const popcount = (v) => { let n = 0; for (let x = BigInt(v); x; x >>= 1n) n += Number(x & 1n); return n; };

function view(canvas, x0, y0, x1, y1) {
  const ctx = canvas.getContext("2d");
  const s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
  const P = (x, y) => [(x - x0) * s, canvas.height - (y - y0) * s];
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  return { ctx, s, P };
}

function drawSite(v) {
  const { ctx, s, P } = v;
  if (!site) return;
  ctx.fillStyle = "#8b949e";
  for (const o of site.obstacles) {
    ctx.save();
    const [cx, cy] = P(o.center[0], o.center[1]);
    ctx.translate(cx, cy);
    ctx.rotate(-o.yaw);
    ctx.beginPath();
    if (o.round) ctx.arc(0, 0, o.half[0] * s, 0, 2 * Math.PI);
    else ctx.rect(-o.half[0] * s, -o.half[1] * s, 2 * o.half[0] * s, 2 * o.half[1] * s);
    ctx.fill();
    ctx.restore();
  }
  site.targets.forEach((t, i) => {
    const [x, y] = P(t.pos[0], t.pos[1]);
    const visited = last && (BigInt(last.visited) >> BigInt(i)) & 1n;
    ctx.beginPath();
    ctx.arc(x, y, 5, 0, 2 * Math.PI);
    ctx.strokeStyle = t.kind === "fire" ? "#d9480f" : "#7048e8";
    ctx.lineWidth = 2;
    if (visited) { ctx.fillStyle = ctx.strokeStyle; ctx.fill(); } else ctx.stroke();
  });
}

function drawPlan(v, f) {
  const { ctx, P } = v;
  if (f.region.length > 2) {
    ctx.beginPath();
    f.region.forEach((p, i) => { const [x, y] = P(p[0], p[1]); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
    ctx.closePath();
    ctx.fillStyle = "#3c9cff22"; ctx.fill();
    ctx.strokeStyle = "#3c9cff"; ctx.lineWidth = 1.5; ctx.stroke();
  }
  if (f.route.length > 0) {
    ctx.beginPath();
    f.route.forEach((p, i) => { const [x, y] = P(p[0], p[1]); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
    ctx.strokeStyle = "#1a7f37"; ctx.setLineDash([6, 4]); ctx.lineWidth = 2; ctx.stroke(); ctx.setLineDash([]);
  }
}

function drawRobots(v, f, arrows) {
  const { ctx, s, P } = v;
  for (const r of f.robots) {
    const [x, y] = P(r[0], r[1]);
    ctx.beginPath(); ctx.arc(x, y, arrows ? 5 : 3, 0, 2 * Math.PI);
    ctx.fillStyle = "#cf222e"; ctx.fill();
    if (arrows) {
      const [ex, ey] = P(r[0] + r[3], r[1] + r[4]);
      ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(ex, ey);
      ctx.strokeStyle = "#1d2330"; ctx.lineWidth = 1.5; ctx.stroke();
    }
  }
  return s;
}

function draw(f) {
  if (site) {
    const b = site.bounds;
    const v = view($("site"), b[0], b[1], b[2], b[3]);
    drawSite(v); drawPlan(v, f); drawRobots(v, f, false);
  }
  const n = f.robots.length || 1;
  const cx = f.robots.reduce((a, r) => a + r[0], 0) / n, cy = f.robots.reduce((a, r) => a + r[1], 0) / n;
  const v = view($("team"), cx - 30, cy - 30, cx + 30, cy + 30);
  drawSite(v); drawPlan(v, f); drawRobots(v, f, true);
  $("team").dataset.robots = JSON.stringify(f.robots.map((r) => [r[0], r[1], r[2]]));
}

buildRows();
connect();
requestAnimationFrame(tickAge);

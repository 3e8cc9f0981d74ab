// The Guarded Swarms console: reads the live node through /api, redraws on every change the
// server announces over /api/stream, and ticks its clocks and countdowns itself in between
// (the server publishes only when something happened). Everything is drawn here (SVG);
// nothing is fetched from outside this server, and nothing is written as inline style or
// script (the server's Content-Security-Policy forbids both).
"use strict";

const S = { csrf: null, role: null, view: "map", net: null, place: null, transition: null, stream: null, st: null, stAt: 0, at: null };
const $ = (sel) => document.querySelector(sel);
const SVG = ["svg", "g", "circle", "rect", "line", "path", "text", "polygon", "polyline", "defs", "marker", "title"];
const el = (tag, attrs = {}, ...kids) => {
  const e = SVG.includes(tag) ? document.createElementNS("http://www.w3.org/2000/svg", tag) : document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined) continue;
    if (k === "onclick") e.addEventListener("click", v);
    else if (k === "text") e.textContent = v;
    else if (k === "style") e.style.cssText = v; // CSSOM, which the CSP allows
    else e.setAttribute(k, v);
  }
  for (const k of kids) if (k !== null && k !== undefined) e.append(k);
  return e;
};

// --- values for people ------------------------------------------------------------------

const num = (x, d = 1) => (typeof x === "number" && isFinite(x) ? x.toFixed(d) : "–");
const secs = (x) => (typeof x === "number" ? `${num(x, 1)} s` : "–");
const age = (x) => {
  if (typeof x !== "number") return "–";
  if (x < 60) return `${x.toFixed(0)} s`;
  return `${Math.floor(x / 60)} min ${(x % 60).toFixed(0)} s`;
};
const position = (p) => (Array.isArray(p) ? `${p[0].toFixed(0)} m E, ${p[1].toFixed(0)} m N${p.length > 2 ? `, ${p[2].toFixed(0)} m up` : ""}` : "–");
function value(v) {
  if (v && typeof v === "object" && Array.isArray(v.$pos)) return position(v.$pos);
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(2);
  if (typeof v === "string") return v.length > 40 && /^[0-9a-f]+$/.test(v) ? `${v.slice(0, 12)}…` : v;
  if (Array.isArray(v)) return `[${v.map(value).join(", ")}]`;
  if (v && typeof v === "object") return `{${Object.entries(v).map(([k, x]) => `${k}: ${value(x)}`).join(", ")}}`;
  return String(v);
}
// Signed fields are long hex: people compare a signature's verdict and its key, not its bytes.
const HIDDEN = new Set(["signature", "public", "evidence_digest", "nonce"]);
const payload = (p) => Object.entries(p || {}).filter(([k]) => !HIDDEN.has(k)).map(([k, v]) => `${k} ${value(v)}`).join(" · ");

async function api(path, opts = {}) {
  const headers = { "Content-Type": "application/json" };
  if (S.csrf) headers["X-CSRF-Token"] = S.csrf;
  const r = await fetch(path, { credentials: "same-origin", ...opts, headers });
  const text = await r.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch (_) { body = { error: text }; }
  if (!r.ok) throw Object.assign(new Error((body && body.error) || r.statusText), { status: r.status });
  return body;
}

// --- session ----------------------------------------------------------------------------

async function loggedIn(s) {
  S.csrf = s.csrf; S.role = s.role;
  $("#who").textContent = `${s.user} (${s.role})`;
  $("#login").hidden = true; $("#tabs").hidden = false; document.querySelector("main").hidden = false;
  $("#logout").hidden = false;
  $("#controls").hidden = s.role !== "operator";
  S.net = await api("/api/net");
  fillSelects();
  openStream();
  show(S.view);
}

$("#login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("#login-error").textContent = "";
  try {
    const s = await api("/api/login", { method: "POST", body: JSON.stringify({ user: $("#user").value, password: $("#password").value }) });
    await loggedIn(s);
  } catch (e) { $("#login-error").textContent = e.message; }
});

$("#logout").addEventListener("click", async () => {
  try { await api("/api/logout", { method: "POST", body: "{}" }); } catch (_) { /* gone anyway */ }
  location.reload();
});

for (const action of ["pause", "step", "resume"]) {
  $(`#${action}`).addEventListener("click", async () => {
    try { await api("/api/control", { method: "POST", body: JSON.stringify({ action }) }); refresh(); }
    catch (e) { $("#status").textContent = e.message; }
  });
}

function openStream() {
  if (S.stream) S.stream.close();
  S.stream = new EventSource("/api/stream");
  let pending = false;
  S.stream.addEventListener("change", () => {
    if (pending) return;
    pending = true;
    setTimeout(() => { pending = false; refresh(); }, 150);
  });
  S.stream.onerror = () => { $("#status").textContent = "reconnecting"; $("#status").className = ""; };
}

// The console's clock between publications: the server's, moved on at its speed.
function clock() {
  if (!S.st) return 0;
  return S.st.paused ? S.st.clock : S.st.clock + ((Date.now() - S.stAt) / 1000) * S.st.speed;
}

function tick() {
  if (!S.st) return;
  const now = S.at ? S.at.t : clock();
  $("#clock").textContent = `${S.st.utc ? S.st.utc.replace("T", " ").replace(/\.\d+Z$/, "Z") : ""} · t = ${now.toFixed(0)} s`;
  for (const c of document.querySelectorAll(".countdown[data-expiry]")) {
    const left = Number(c.dataset.expiry) - now;
    c.textContent = left > 0 ? `${left.toFixed(0)} s left` : "expired";
    c.classList.toggle("urgent", left < 30);
  }
  for (const a of document.querySelectorAll(".evidence-age[data-seen]")) {
    a.textContent = `${age(now - Number(a.dataset.seen))} ago (last report at ${Number(a.dataset.seen).toFixed(0)} s)`;
  }
}
setInterval(tick, 1000);

// --- views ------------------------------------------------------------------------------

for (const b of document.querySelectorAll("#tabs button")) b.addEventListener("click", () => show(b.dataset.view));

function show(view) {
  S.view = view;
  for (const b of document.querySelectorAll("#tabs button")) b.classList.toggle("active", b.dataset.view === view);
  for (const v of document.querySelectorAll(".view")) v.hidden = v.id !== `view-${view}`;
  refresh();
}

async function refresh() {
  try {
    const st = await api("/api/state");
    S.st = st; S.stAt = Date.now();
    $("#status").textContent = st.replay ? "replay" : st.paused ? "paused" : "live";
    $("#status").className = st.paused ? "paused" : "live";
    if (st.replay) await replayBar(st);
    $("#queue-count").textContent = st.awaiting ? `(${st.awaiting})` : "";
    tick();
    await drawNotices();
    if (S.view === "net") drawNet(S.at ? { ...st, counts: S.at.counts, last_firing: S.at.last_firing, enabled: [] } : st);
    if (S.view === "places") await drawPlace();
    if (S.view === "transitions") await drawTransition();
    if (S.view === "map") await drawMap();
    if (S.view === "queue") await drawQueue();
    if (S.view === "record") await drawRecord();
  } catch (e) {
    if (e.status === 401) location.reload();
  }
}

// A replay: the scrubber picks an engine time, the server reads the marking then from the
// record, and the net and place views show it.
async function replayBar(st) {
  const bar = $("#replay-bar"), scrub = $("#scrub");
  if (bar.hidden) {
    bar.hidden = false; $("#controls").hidden = true;
    scrub.max = String(st.end); scrub.value = String(st.end);
    scrub.addEventListener("input", () => { clearTimeout(S.scrubbing); S.scrubbing = setTimeout(scrubTo, 60); });
  }
  if (!S.at) await scrubTo();
}

async function scrubTo() {
  const t = Number($("#scrub").value);
  S.at = await api(`/api/replay?t=${t}`);
  $("#scrub-t").textContent = `t = ${t.toFixed(1)} s of ${S.at.end.toFixed(1)} s · ${S.at.events} events${S.at.last_firing ? ` · last firing ${S.at.last_firing.transition} at ${secs(S.at.last_firing.t)}` : ""}`;
  if (S.view === "net") drawNet({ ...S.st, counts: S.at.counts, last_firing: S.at.last_firing, enabled: [] });
  if (S.view === "places") await drawPlace();
}

// Alerts in the header, and every threat that expired unanswered, stay in sight.
async function drawNotices() {
  const r = await api("/api/events?limit=1");
  const alarms = r.safety.filter((a) => a.level === "alarm");
  $("#alert-badge").hidden = !alarms.length;
  $("#alert-badge").textContent = alarms.length ? `${alarms.length} board alert${alarms.length > 1 ? "s" : ""}: ${[...new Set(alarms.map((a) => `${a.vehicle} ${a.action}`))].join(", ")}` : "";
  const missed = r.decisions.filter((d) => d.decision === "not answered");
  const full = S.st && S.st.tak_full ? [el("div", { class: "notice", "data-notice": "tak-full" }, S.st.tak_full)] : [];
  $("#notices").replaceChildren(...full, ...missed.map((d) => el("div", { class: "notice", "data-threat": String(d.threat) }, `${d.label || "threat"} #${d.threat} expired at ${secs(d.t)} with no decision: recorded as not answered.`)));
}

function fillSelects() {
  const ps = $("#place-select"), ts = $("#transition-select");
  ps.replaceChildren(...S.net.places.map((p) => el("option", { value: p.name, text: p.name })));
  ts.replaceChildren(...S.net.transitions.map((t) => el("option", { value: t.name, text: t.name })));
  ps.onchange = () => { S.place = ps.value; $("#place-evidence").replaceChildren(); drawPlace(); };
  ts.onchange = () => { S.transition = ts.value; drawTransition(); };
  S.place = S.place || ps.value; S.transition = S.transition || ts.value;
}

// Net: places in layers by distance from the sensor places, transitions between them.
function layout(net) {
  const layer = {};
  for (const p of net.places) if (p.topics.length) layer["p:" + p.name] = 0;
  for (let round = 0; round < 20; round++) {
    for (const t of net.transitions) {
      const ins = [...t.inputs, ...t.reads].map((p) => layer["p:" + p]).filter((x) => x !== undefined);
      if (!ins.length) continue;
      const lt = Math.max(...ins) + 1;
      layer["t:" + t.name] = lt;
      for (const o of t.outputs) if (layer["p:" + o] === undefined || layer["p:" + o] < lt + 1) layer["p:" + o] = lt + 1;
    }
  }
  const cols = {};
  for (const [k, l] of Object.entries(layer)) (cols[l] = cols[l] || []).push(k);
  const pos = {};
  for (const [l, ks] of Object.entries(cols)) ks.forEach((k, i) => { pos[k] = [40 + l * 95, 40 + i * 70]; });
  const height = Math.max(...Object.values(cols).map((c) => c.length)) * 70 + 40;
  return { pos, width: 40 + (Math.max(...Object.keys(cols).map(Number)) + 1) * 95, height };
}

function drawNet(st) {
  const svg = $("#net-svg");
  const { pos, width, height } = layout(S.net);
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  const defs = el("defs", {},
    el("marker", { id: "arrow", viewBox: "0 0 10 10", refX: "10", refY: "5", markerWidth: "6", markerHeight: "6", orient: "auto" }, el("path", { d: "M0,0 L10,5 L0,10 z", fill: "#889" })),
    el("marker", { id: "dot", viewBox: "0 0 10 10", refX: "5", refY: "5", markerWidth: "6", markerHeight: "6" }, el("circle", { cx: "5", cy: "5", r: "4", fill: "#c92a2a" })));
  const g = el("g");
  const last = st.last_firing && st.last_firing.transition;
  const enabled = new Set(st.enabled || []);
  const line = (a, b, cls) => {
    if (!pos[a] || !pos[b]) return null;
    return el("line", { class: cls, x1: pos[a][0], y1: pos[a][1], x2: pos[b][0] - (b.startsWith("p:") ? 14 : 5), y2: pos[b][1] });
  };
  for (const t of S.net.transitions) {
    for (const p of t.inputs) g.append(line("p:" + p, "t:" + t.name, "arc") || "");
    for (const p of t.reads) g.append(line("p:" + p, "t:" + t.name, "arc read") || "");
    for (const p of t.inhibitors) g.append(line("p:" + p, "t:" + t.name, "arc inhibitor") || "");
    for (const p of t.outputs) g.append(line("t:" + t.name, "p:" + p, "arc") || "");
  }
  for (const p of S.net.places) {
    const at = pos["p:" + p.name]; if (!at) continue;
    const n = st.counts[p.name] || 0;
    g.append(el("g", { class: "place" + (n ? " marked" : ""), "data-name": p.name, transform: `translate(${at[0]},${at[1]})`, onclick: () => { S.place = p.name; $("#place-select").value = p.name; $("#place-evidence").replaceChildren(); show("places"); } },
      el("title", { text: p.doc }), el("circle", { r: "14" }), el("text", { "text-anchor": "middle", y: "4", text: String(n) }),
      el("text", { "text-anchor": "middle", y: "28", text: p.name })));
  }
  for (const t of S.net.transitions) {
    const at = pos["t:" + t.name]; if (!at) continue;
    const cls = "transition" + (enabled.has(t.name) ? " enabled" : "") + (t.name === last ? " last-fired" : "");
    g.append(el("g", { class: cls, "data-name": t.name, transform: `translate(${at[0]},${at[1]})`, onclick: () => { S.transition = t.name; $("#transition-select").value = t.name; show("transitions"); } },
      el("title", { text: enabled.has(t.name) ? "enabled now" : t.name }),
      el("rect", { x: "-5", y: "-16", width: "10", height: "32" }), el("text", { "text-anchor": "middle", y: "-20", text: t.name.split("_")[0] })));
  }
  svg.replaceChildren(defs, g);
}

function evidenceTree(ev) {
  if (!ev) return el("p", { text: "no evidence" });
  const t = ev.token;
  const how = ev.origin === "fired" ? `by ${ev.transition}` : `input from ${t.source}`;
  return el("ul", {}, el("li", {}, el("b", { text: `${t.label} #${t.id}` }), ` ${how} at ${secs(t.t)} (confidence ${num(t.confidence, 2)}) `,
    el("span", { class: "hint", text: payload(t.payload) }), ...(ev.from || []).map(evidenceTree)));
}

async function showEvidence(id, into) {
  try { into.replaceChildren(el("h4", { text: `Provenance of #${id}` }), evidenceTree(await api(`/api/tokens/${id}/evidence`))); }
  catch (e) { into.textContent = e.message; }
}

// A time axis: ticks every `step` seconds between t0 and t1.
function axis(X, t0, t1, y) {
  const span = Math.max(1, t1 - t0), step = [1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1800, 3600].find((s) => span / s <= 10) || 7200;
  const out = [el("line", { x1: X(t0), x2: X(t1), y1: y, y2: y, stroke: "#99a" })];
  for (let t = Math.ceil(t0 / step) * step; t <= t1; t += step) {
    out.push(el("line", { x1: X(t), x2: X(t), y1: y, y2: y + 5, stroke: "#99a" }), el("text", { x: X(t), y: y + 16, "text-anchor": "middle", fill: "#556", text: `${t} s` }));
  }
  return out;
}

async function drawPlace() {
  if (!S.place) return;
  const p = S.at ? { tokens: S.at.places[S.place] || [], total: S.at.counts[S.place] || 0, history: [] } : await api(`/api/places/${encodeURIComponent(S.place)}?limit=100`);
  const now = S.at ? S.at.t : clock();
  const rows = p.tokens.map((t) => {
    const left = Math.max(0, t.expiry - now), frac = t.ttl > 0 ? left / t.ttl : 0;
    return el("tr", { class: "token", "data-id": String(t.id), onclick: () => showEvidence(t.id, $("#place-evidence")) },
      el("td", { text: `#${t.id}` }), el("td", { text: t.label }), el("td", { text: t.source }), el("td", { text: num(t.confidence, 2) }),
      el("td", {}, el("span", { class: "ttlbox" }, el("span", { class: "ttl", style: `width:${(frac * 120).toFixed(0)}px` })), ` ${left.toFixed(0)} s left`),
      el("td", { class: "values", text: payload(t.payload) }),
      el("td", { text: t.provenance.map((x) => "#" + x).join(" ") }));
  });
  $("#place-tokens").replaceChildren(el("table", {}, el("tr", {}, ...["token", "label", "source", "conf", "TTL", "values", "provenance"].map((h) => el("th", { text: h }))), ...rows),
    el("p", { class: "hint", text: rows.length ? `${p.total} live token${p.total === 1 ? "" : "s"}${p.total > rows.length ? ` (first ${rows.length} shown)` : ""}. Click a token for its provenance.` : "No live token." }));
  // Over time: one bar per token this place held, from its time until it left (or, while it
  // is here, until its expiry).
  const svg = $("#place-history"), h = p.history;
  const ends = h.map((x) => (x.left !== null && x.left !== undefined ? x.left : Math.min(x.expiry, now)));
  const t1 = Math.max(now, ...ends), t0 = Math.min(now, ...h.map((x) => x.t));
  const X = (t) => 20 + ((t - t0) / Math.max(1, t1 - t0)) * 960;
  const H = 30 + h.length * 14;
  svg.setAttribute("viewBox", `0 0 1000 ${Math.max(80, H + 20)}`);
  svg.replaceChildren(...axis(X, t0, t1, H), el("line", { x1: X(now), x2: X(now), y1: 0, y2: H, stroke: "#d9480f" }),
    ...h.map((x, i) => el("g", { class: "held", onclick: () => showEvidence(x.id, $("#place-evidence")) },
      el("title", { text: `#${x.id} ${x.label}: ${secs(x.t)} to ${x.left !== null && x.left !== undefined ? `${secs(x.left)} (${x.how})` : `expiry at ${secs(x.expiry)}`}` }),
      el("rect", { x: X(x.t), y: 10 + i * 14, width: Math.max(2, X(ends[i]) - X(x.t)), height: 10, fill: x.how === "consumed" ? "#2d8a4e" : x.how === "expired" ? "#adb5bd" : "#4a90d9" }),
      el("text", { x: X(x.t) + 3, y: 19 + i * 14, text: `#${x.id} ${x.label}`, fill: "#123" }))));
}

function describeBlocked(w) {
  if (!w) return "unknown";
  if (w.enabled) return `enabled now on ${w.tokens.map((x) => "#" + x).join(", ")}`;
  const b = w.blocked;
  switch (b.why) {
    case "missing_token": return `missing token: nothing usable in ${b.place}`;
    case "window_closed": return `window closed: the tokens in ${b.place} are not within ${b.bound} s of the others`;
    case "inhibited": return `inhibitor present: ${b.label} #${b.token} in ${b.place} (${b.scope})`;
    case "guard_false": return `guard false for ${b.tokens.map((x) => "#" + x).join(", ")}`;
    case "output_place_full": return `output place ${b.place} is full`;
    default: return value(b);
  }
}

async function drawTransition() {
  if (!S.transition) return;
  const asked = S.transition;
  const t = await api(`/api/transitions/${encodeURIComponent(asked)}`);
  // An answer for a transition no longer selected arrives late: drawing it would put the
  // wrong editor under the selection.
  if (S.transition !== asked) return;
  $("#transition-detail").replaceChildren(
    el("p", { text: t.doc }),
    el("table", {},
      el("tr", {}, el("th", { text: "guard" }), el("td", { text: t.guard || "(none)" })),
      el("tr", {}, el("th", { text: "window" }), el("td", { text: t.window ? `${t.window.rule} ≤ ${t.window.bound_s} s` : "(none)" })),
      el("tr", {}, el("th", { text: "inputs / reads / inhibitors" }), el("td", { text: `${t.inputs.join(", ")} / ${t.reads.join(", ") || "-"} / ${t.inhibitors.join(", ") || "-"}` })),
      el("tr", {}, el("th", { text: "why not enabled now" }), el("td", { id: "why-not", text: describeBlocked(t.why_not) }))),
    el("h4", { text: "Recent firings" }),
    ...(t.recent.length ? t.recent.map((f) => el("div", { class: "event", text: `${secs(f.t)} firing ${f.firing}: bound ${f.bound.map((b) => `${b.label} #${b.token}`).join(", ")} → ${f.produced.map((p) => `${p.token.label} #${p.token.id}`).join(", ")}` })) : [el("p", { class: "hint", text: "not fired yet" })]));
  drawEditor(t);
  drawChanges();
}

// Traced editing: the guard and each output's confidence, lifetime and payload expressions.
// Check shows the diff and whether the net still compiles and keeps every property of the
// deployment's input space; only an engineer may then sign and apply that very edit.
function drawEditor(t) {
  const box = $("#transition-edit");
  const key = `${t.name}@${t.net_version}`;
  if (box.dataset.key === key) return; // keep what the engineer is typing
  box.dataset.key = key;
  const guard = el("textarea", { id: "edit-guard", rows: "3", cols: "100" });
  guard.value = t.guard || "";
  const outs = (Array.isArray(t.output_text) ? t.output_text : []).map((o, i) => {
    const conf = el("input", { class: "edit-confidence", size: "60", "data-output": String(i) });
    conf.value = o.confidence || "";
    const ttl = el("input", { class: "edit-ttl", size: "8", inputmode: "decimal", "data-output": String(i) });
    ttl.value = o.ttl_s === undefined ? "" : String(o.ttl_s);
    const fields = Object.entries(o.payload || {}).map(([f, x]) => {
      const inp = el("input", { class: "edit-field", size: "60", "data-output": String(i), "data-field": f });
      inp.value = x;
      return el("div", {}, el("label", { text: `${f} = ` }), inp);
    });
    return el("fieldset", {}, el("legend", { text: `output ${i}: ${o.label} → ${o.place}` }),
      el("div", {}, el("label", { text: "confidence = " }), conf), el("div", {}, el("label", { text: "ttl_s = " }), ttl), ...fields);
  });
  const result = el("div", { id: "edit-result", class: "result" });
  const diff = el("pre", { id: "edit-diff", class: "diff" });
  const reason = el("input", { id: "edit-reason", size: "60", placeholder: "why (required to apply)" });
  const apply = el("button", { id: "edit-apply", disabled: "", text: "Sign and apply" });
  let checked = null;
  const edit = () => {
    const outputs = (Array.isArray(t.output_text) ? t.output_text : []).map((o, i) => {
      const e = { payload: {} };
      const c = box.querySelector(`.edit-confidence[data-output="${i}"]`).value.trim();
      if (c !== (o.confidence || "")) e.confidence = c;
      const ttl = box.querySelector(`.edit-ttl[data-output="${i}"]`).value.trim();
      if (ttl !== "" && Number(ttl) !== o.ttl_s) e.ttl_s = Number(ttl);
      box.querySelectorAll(`.edit-field[data-output="${i}"]`).forEach((f) => { if (f.value.trim() !== o.payload[f.dataset.field]) e.payload[f.dataset.field] = f.value.trim(); });
      return e;
    });
    const g = guard.value.trim();
    return { transition: t.name, ...(g !== (t.guard || "") ? { guard: g } : {}), ...(outputs.some((o) => o.confidence !== undefined || o.ttl_s !== undefined || Object.keys(o.payload).length) ? { outputs } : {}) };
  };
  const show = (r) => {
    result.className = r.ok || r.applied ? "result ok" : "result error";
    result.textContent = r.applied ? `applied: the net is at version ${r.version}` : r.applied === false ? `refused by the node: ${r.why}` : r.ok ? `checked: ${r.why}` : `would be refused: ${r.why}`;
    if (r.counterexample) result.append(el("pre", { class: "counterexample", text: `counterexample (input lines that replay it):\n${r.counterexample}` }));
    diff.textContent = r.diff || "";
  };
  // An applied change redraws the editor for the new version: what the node said stays.
  if (S.applied) { show(S.applied); S.applied = null; }
  const check = el("button", { id: "edit-check", onclick: async () => {
    result.className = "result"; result.textContent = "checking…"; apply.disabled = true;
    try {
      const e = edit();
      const r = await api("/api/net/check", { method: "POST", body: JSON.stringify({ edit: e }) });
      show(r);
      checked = r.ok ? JSON.stringify(e) : null;
      apply.disabled = !(r.ok && S.role === "engineer");
    } catch (err) { result.className = "result error"; result.textContent = err.message; }
  }, text: "Check" });
  apply.onclick = async () => {
    const e = edit();
    if (JSON.stringify(e) !== checked) { result.className = "result error"; result.textContent = "the edit changed since it was checked: check it again"; apply.disabled = true; return; }
    if (!reason.value.trim()) { result.className = "result error"; result.textContent = "a change needs a reason"; return; }
    try {
      const r = await api("/api/net/change", { method: "POST", body: JSON.stringify({ edit: e, reason: reason.value }) });
      show(r);
      apply.disabled = true;
      if (r.applied) {
        // Redrawn for the new version (the stream may have done so already, before this
        // answer came): the node's answer is shown in the editor as it now stands.
        S.applied = r;
        box.dataset.key = "";
        await drawTransition();
      }
    } catch (err) { result.className = "result error"; result.textContent = err.message; }
  };
  box.replaceChildren(el("h4", { text: `Edit ${t.name} (net version ${t.net_version})` }),
    el("div", {}, el("label", { text: "guard" })), guard, ...outs,
    el("div", { class: "actions" }, check, ...(S.role === "engineer" ? [reason, apply] : [el("span", { class: "hint", text: " only engineers may sign and apply a change" })])),
    result, diff);
}

async function drawChanges() {
  const cs = await api("/api/net/changes");
  $("#net-changes").replaceChildren(...(cs.length ? cs.slice().reverse().map((c) => el("div", { class: "change", "data-version": String(c.version) },
    el("b", { text: `version ${c.version} at ${secs(c.t)}: ${c.transition}, by ${c.by} (${c.key}): ${c.reason}` }),
    el("pre", { class: "diff", text: c.diff }))) : [el("p", { class: "hint", text: "none yet" })]));
}

// --- the tactical picture -----------------------------------------------------------------

const COLOUR = { mission: "#d9480f", subject: "#c92a2a", evidence: "#e67700", observation: "#1971c2", lost: "#868e96" };

async function drawMap() {
  const m = await api("/api/map");
  const now = clock();
  const svg = $("#map-svg");
  const Y = (n) => -n; // north up
  const kids = [
    el("rect", { x: -8000, y: Y(9000), width: 16000, height: 9000, fill: "#cfe3f5" }),
    el("rect", { x: -8000, y: 0, width: 16000, height: 3000, fill: "#efe6cf" }),
  ];
  // A 1 km grid, labelled along the shore and the meridian through the site.
  for (let e = -8000; e <= 8000; e += 1000) kids.push(el("line", { class: "grid", x1: e, y1: Y(9000), x2: e, y2: 3000, stroke: "#fff", "stroke-width": 6, opacity: 0.7 }));
  for (let n = -3000; n <= 9000; n += 1000) kids.push(el("line", { class: "grid", x1: -8000, y1: Y(n), x2: 8000, y2: Y(n), stroke: "#fff", "stroke-width": 6, opacity: 0.7 }));
  for (let n = 1000; n <= 5000; n += 1000) kids.push(el("text", { x: -2950, y: Y(n) - 20, "font-size": "90", fill: "#557", text: `${n / 1000} km N` }));
  kids.push(el("line", { x1: -8000, y1: 0, x2: 8000, y2: 0, stroke: "#7a6a3a", "stroke-width": 12 }));
  // Scale bar: 1 km.
  kids.push(el("g", { class: "scale" }, el("line", { x1: 1500, y1: 900, x2: 2500, y2: 900, stroke: "#123", "stroke-width": 24 }),
    el("text", { x: 2000, y: 850, "text-anchor": "middle", "font-size": "110", text: "1 km" })));
  for (const z of m.zones || []) {
    kids.push(el("polygon", { class: "zone", points: z.polygon.map(([e, n]) => `${e},${Y(n)}`).join(" "), fill: z.kind === "no_engagement" ? "rgba(201,42,42,.18)" : "rgba(230,180,0,.2)", stroke: "#a33" }, el("title", { text: `${z.name} (${z.kind})` })));
    const [e, n] = z.polygon[0];
    kids.push(el("text", { x: e + 40, y: Y(n) - 60, "font-size": "110", fill: "#733", text: z.name }));
  }
  const sensor = {};
  for (const s of m.sensors) {
    sensor[s.name] = s.pos;
    kids.push(el("polygon", { points: `${s.pos[0]},${Y(s.pos[1]) - 90} ${s.pos[0] - 70},${Y(s.pos[1]) + 50} ${s.pos[0] + 70},${Y(s.pos[1]) + 50}`, fill: "#16324f" }, el("title", { text: s.name })));
  }
  for (const t of m.tracks) {
    const colour = COLOUR[t.stale ? "lost" : t.stage] || "#555";
    if (t.pos) {
      const [e, n] = t.pos;
      const g = el("g", { class: "track" + (t.stale ? " stale" : ""), "data-track": t.track, opacity: t.stale ? 0.45 : 1 },
        el("title", { text: `${t.track}: ${t.interpretation}, last seen ${age(now - t.last_seen)} ago${t.stale ? " (stale)" : ""}` }),
        el("circle", { cx: e, cy: Y(n), r: 70, fill: colour, "stroke-dasharray": t.stale ? "30 20" : null, stroke: t.stale ? "#333" : null, "stroke-width": t.stale ? 12 : null }));
      if (typeof t.speed_mps === "number" && typeof t.heading_deg === "number" && !t.stale) {
        // Where it will be in 60 s at its present speed and heading.
        const r = (t.heading_deg * Math.PI) / 180, d = t.speed_mps * 60;
        g.append(el("line", { class: "vector", x1: e, y1: Y(n), x2: e + Math.sin(r) * d, y2: Y(n + Math.cos(r) * d), stroke: colour, "stroke-width": 18 }));
      }
      g.append(el("text", { x: e + 100, y: Y(n) + 40, "font-size": "120", text: `${t.track}: ${t.interpretation} · ${age(now - t.last_seen)}` }));
      kids.push(g);
    } else if (typeof t.bearing_deg === "number") {
      // A bearing-only report: a line from the sensor that heard it.
      const at = sensor[[...t.sensors][0]] || [0, 0], r = (t.bearing_deg * Math.PI) / 180;
      kids.push(el("g", { class: "track bearing" + (t.stale ? " stale" : ""), "data-track": t.track, opacity: t.stale ? 0.35 : 0.9 },
        el("title", { text: `${t.track}: bearing ${num(t.bearing_deg, 0)}° from ${[...t.sensors].join(", ")}` }),
        el("line", { x1: at[0], y1: Y(at[1]), x2: at[0] + Math.sin(r) * 7000, y2: Y(at[1] + Math.cos(r) * 7000), stroke: colour, "stroke-width": 14, "stroke-dasharray": "80 50" })));
    }
  }
  for (const v of m.vehicles) {
    for (const k of v.tasks) {
      if (!k.to || v.overridden) continue;
      kids.push(el("line", { class: "task", x1: v.pos[0], y1: Y(v.pos[1]), x2: k.to[0], y2: Y(k.to[1]), stroke: "#2d8a4e", "stroke-width": 20, "stroke-dasharray": "60 40" }, el("title", { text: `${v.id}: ${k.label} ${k.role || k.command} for ${k.mission_id}` })));
    }
  }
  for (const [i, v] of m.vehicles.entries()) {
    const g = el("g", { class: "vehicle" + (v.overridden ? " overridden" : ""), "data-vehicle": v.id, "data-mode": v.mode },
      el("title", { text: `${v.id} (${v.kind}): ${v.mode}, ${v.state}. Position: ${v.position_source}. Battery: ${v.battery}. Link: ${v.link}.` }),
      el("rect", { x: v.pos[0] - 60, y: Y(v.pos[1]) - 60, width: 120, height: 120, fill: v.kind === "uav" ? "#2d8a4e" : "#5f3dc4" }),
      el("text", { x: v.pos[0] - 120, y: Y(v.pos[1]) + 220 + i * 150, "font-size": "120", text: `${v.id} · ${v.mode}` }));
    if (v.overridden) {
      g.append(el("path", { class: "cut-mark", d: `M${v.pos[0] - 110},${Y(v.pos[1]) - 110} L${v.pos[0] + 110},${Y(v.pos[1]) + 110} M${v.pos[0] + 110},${Y(v.pos[1]) - 110} L${v.pos[0] - 110},${Y(v.pos[1]) + 110}`, stroke: "#c92a2a", "stroke-width": 30 }),
        el("text", { class: "alert-label", x: v.pos[0] + 130, y: Y(v.pos[1]) - 70, "font-size": "150", "font-weight": "700", fill: "#c92a2a", text: v.overridden }));
    }
    kids.push(g);
  }
  svg.replaceChildren(...kids);
  $("#map-legend").textContent = `${m.frame}; grid 1 km. Tracks: blue observed only, orange fused evidence, red awaiting a decision, dark orange a mission, faded and dashed stale (nothing of it live); lines from a track show where it will be in 60 s; dashed lines from the site are RF bearings. Green squares UAVs, purple UGVs, where their simulated flights have taken them (at their bases until tasked); green dashes to their tasks' goals; a red cross a safety board's override. Shaded: no-engagement zone and civilian corridor.`;
  drawTrackTable(m, now);
  const alerts = await api("/api/alerts");
  $("#alerts").replaceChildren(...(alerts.length ? alerts.slice().reverse().map((a) => el("div", { class: `alert ${a.level}`, "data-vehicle": a.vehicle, "data-action": a.action, text: `${secs(a.t)} ${a.vehicle} ${a.action} (${a.channel}${a.cause ? `: ${a.cause}` : ""})` })) : [el("p", { class: "hint", text: "no board has intervened" })]));
  $("#vehicles").replaceChildren(...m.vehicles.map((v) => el("div", { class: "vehicle-row", "data-vehicle": v.id, "data-state": v.state, title: `battery: ${v.battery}; link: ${v.link}` },
    el("b", { text: `${v.id} (${v.kind}) · ${v.mode}` }), ` · ${v.state}${typeof v.speed_mps === "number" && v.speed_mps > 0 ? ` at ${num(v.speed_mps, 1)} m/s` : ""} · at ${position(v.pos)}${v.tasks.length && !v.overridden ? ` → ${position(v.tasks[0].to)}` : ""}`)));
}

function drawTrackTable(m, now) {
  $("#tracks-total").textContent = m.tracks_total > m.tracks.length ? `(${m.tracks.length} of ${m.tracks_total}, most pressing first)` : `(${m.tracks_total})`;
  const head = el("tr", {}, ...["track", "class", "state", "last seen", "age", "sensors", "position", "speed / heading"].map((h) => el("th", { text: h })));
  const rows = m.tracks.map((t) => el("tr", { class: "track-row" + (t.stale ? " stale" : ""), "data-track": t.track, "data-stage": t.stage },
    el("td", { text: t.track }), el("td", { text: t.interpretation }), el("td", { text: t.stale ? `${t.stage} (stale)` : t.stage }),
    el("td", { text: secs(t.last_seen) }), el("td", { text: age(now - t.last_seen) }), el("td", { text: [...t.sensors].join(", ") }),
    el("td", { text: t.pos ? position(t.pos) : typeof t.bearing_deg === "number" ? `bearing ${num(t.bearing_deg, 0)}°` : "–" }),
    el("td", { text: typeof t.speed_mps === "number" ? `${num(t.speed_mps, 1)} m/s${typeof t.heading_deg === "number" ? ` · ${num(t.heading_deg, 0)}°` : ""}` : "–" })));
  $("#track-table").replaceChildren(head, ...rows);
}

// --- decisions ----------------------------------------------------------------------------

function decisionText(d) {
  const sig = d.refused ? `REFUSED by the gate: ${d.refused}` : d.key ? `signed with ${d.key} (${d.fingerprint || "?"}), admitted${d.unused ? `, but no mission was released (${d.unused})` : ""}` : "";
  return `${secs(d.t)} ${d.user || "nobody"}: ${d.decision} #${d.threat}${d.target ? ` (${d.target})` : ""}: ${d.reason}${sig ? ` — ${sig}` : ""}${d.missions && d.missions.length ? ` → ${d.missions.join(", ")}` : ""}`;
}

function previewText(p) {
  if (!Array.isArray(p)) return (p && p.error) || "no preview";
  if (!p.length) return "nothing: the net would not release a mission now";
  return p.map((x) => (x.refused ? `refused: ${x.refused}` : `${x.label}${x.vehicle ? ` for ${x.vehicle}` : ""}${x.role ? ` (${x.role})` : ""}${x.to ? ` to ${position(x.to)}` : ""}`)).join("; ");
}

async function drawQueue() {
  const q = await api("/api/queue");
  const out = $("#decision-result");
  const cards = q.map((t) => {
    const ev = el("div", { class: "evidence", hidden: "" }, evidenceTree(t.evidence));
    const reason = el("input", { class: "reason", placeholder: "reason (required)", size: "50" });
    const confirm = el("div", { class: "confirm", hidden: "" });
    const decide = async (decision) => {
      out.className = "result"; out.textContent = "…";
      try {
        const r = await api(`/api/queue/${t.id}/decision`, { method: "POST", body: JSON.stringify({ decision, reason: reason.value }) });
        out.className = r.unused ? "result error" : "result ok";
        out.textContent = `${r.decision} ${r.mission_type || ""} signed by ${r.user} (${r.key}, ${r.fingerprint})` + (r.missions.length ? `: mission ${r.missions.join(", ")} released and dispatched` : r.produced && r.produced.length ? `: the net formed ${r.produced.join(", ")}` : r.unused ? `, admitted, but the net formed nothing from it: ${r.unused}` : "");
        confirm.hidden = true;
        refresh();
      } catch (e) { out.className = "result error"; out.textContent = e.message; }
    };
    // A decision is two steps: the button says what it will do, the confirmation repeats it
    // with what will be dispatched, and only the confirmation sends. A held conflict is
    // resolved: its Remote ID declared spoofed (approve) or its traffic confirmed civilian.
    const conflict = t.mission_type === "conflict_resolution";
    const words = conflict
      ? { approve: `Declare the Remote ID on ${t.target}'s bearing spoofed (#${t.id})?`, deny: `Confirm ${t.target} (#${t.id}) civilian traffic?`,
          approved: ` It forms: ${previewText(t.preview)}.`, denied: " Its hostile reading is discarded as ConfirmedCivilian; nothing forms from it.",
          yes: "Declare spoofed…", no: "Confirm civilian…", confirmYes: "Confirm: spoofed", confirmNo: "Confirm: civilian" }
      : { approve: `Approve interception of ${t.target} (#${t.id})?`, deny: `Deny interception of ${t.target} (#${t.id})?`,
          approved: ` It dispatches: ${previewText(t.preview)}.`, denied: " No mission will be released for it.",
          yes: "Approve…", no: "Deny…", confirmYes: "Confirm approval", confirmNo: "Confirm denial" };
    const ask = (decision) => {
      if (!reason.value.trim()) { out.className = "result error"; out.textContent = "a decision needs a reason"; return; }
      confirm.hidden = false;
      confirm.replaceChildren(
        el("p", {}, el("b", { text: decision === "approve" ? words.approve : words.deny }),
          decision === "approve" ? words.approved : words.denied),
        el("button", { class: decision === "approve" ? "approve confirm-approve" : "deny confirm-deny", onclick: () => decide(decision), text: decision === "approve" ? words.confirmYes : words.confirmNo }),
        el("button", { class: "cancel", onclick: () => { confirm.hidden = true; }, text: "Cancel" }));
    };
    const check = t.zone_check || {};
    const against = (t.held_against || []).map((a) => {
      const r = (a.reports || []).map((x) => `${x.label} from ${x.source}${x.payload.uas_id ? `, Remote ID ${x.payload.uas_id}` : ""}${x.payload.signature ? `, ${x.payload.signature}` : ""}`).join("; ");
      return `${a.label} #${a.id}${typeof a.payload.bearing_deg === "number" ? ` (bearing ${num(a.payload.bearing_deg, 0)}°)` : ""}, live until ${secs(a.expiry)}${r ? ` — ${r}` : ""}`;
    });
    return el("div", { class: conflict ? "threat conflict" : "threat", "data-id": String(t.id), "data-label": t.label },
      el("h4", { text: conflict ? `${t.label} #${t.id} — target ${t.target}: hostile reading held against civilian traffic` : `${t.label} #${t.id} — target ${t.target}` }),
      el("div", { class: "facts" },
        el("span", { text: "Expires" }), el("span", {}, el("span", { class: "countdown", "data-expiry": String(t.expiry) }), ` (at ${secs(t.expiry)})`),
        el("span", { text: "Evidence" }), el("span", {}, el("span", { class: "evidence-age", "data-seen": t.evidence_last_seen === null ? "" : String(t.evidence_last_seen) }), ` · ${t.sensors.join(", ")}`),
        el("span", { text: "Confidence" }), el("span", { text: num(t.confidence, 2) }),
        el("span", { text: "Position" }), el("span", { text: position(t.pos) }),
        el("span", { text: "Zones / ROE" }), el("span", { class: `check ${check.ok ? "ok" : "bad"}`, text: check.text || "–" }),
        ...(against.length ? [el("span", { text: "Held against" }), el("span", { class: "held-against", text: against.join("; ") })] : []),
        el("span", { text: conflict ? "Declaring it spoofed forms" : "Approval dispatches" }), el("span", { class: "preview", text: previewText(t.preview) })),
      el("button", { class: "evidence-toggle", onclick: () => { ev.hidden = !ev.hidden; }, text: "Evidence" }), ev,
      ...t.decisions.map((d) => el("p", { class: "hint taken", text: decisionText(d) })),
      S.role === "operator" ? el("div", { class: "actions" }, reason, el("button", { class: "approve", onclick: () => ask("approve"), text: words.yes }), el("button", { class: "deny", onclick: () => ask("deny"), text: words.no })) : el("p", { class: "hint", text: S.role === "engineer" ? "engineers change nets; they cannot authorise" : "viewers cannot authorise" }),
      confirm);
  });
  // Keep what the operator is typing: redraw only when the set of threats changes.
  const ids = q.map((t) => t.id).join(",");
  if ($("#queue").dataset.ids !== ids || !q.length) {
    $("#queue").dataset.ids = ids;
    $("#queue").replaceChildren(...(cards.length ? cards : [el("p", { class: "hint", text: "Nothing awaits authorisation." })]));
  }
  tick();
  const r = await api("/api/events?limit=1");
  $("#queue-decisions").replaceChildren(...(r.decisions.length ? r.decisions.slice().reverse().map((d) => el("div", { class: "event", text: decisionText(d) })) : [el("p", { class: "hint", text: "none yet" })]));
  const ms = await api("/api/missions");
  $("#queue-missions").replaceChildren(...ms.map((m) => el("div", { class: "mission", "data-mission": m.mission_id }, el("b", { text: `${m.mission_id}` }), ` authorised by ${m.authorised_by} at ${secs(m.t)}`)));
}

// --- the record ---------------------------------------------------------------------------

function eventText(e) {
  switch (e.kind) {
    case "token_entered": return `${e.token.label} #${e.token.id} entered ${e.places.join(", ")} from ${e.token.source} · ${payload(e.token.payload)}`;
    case "fired": return `${e.transition} fired: ${e.bound.map((b) => `${b.label} #${b.token}`).join(" + ")} → ${e.produced.map((p) => `${p.token.label} #${p.token.id}`).join(", ")}`;
    case "expired": return `${e.label} #${e.token} expired in ${e.place}`;
    case "token_dropped": return `${e.token.label} #${e.token.id} dropped: ${value(e.reason)}`;
    case "input_rejected": return `input rejected (${e.origin}): ${e.reason}`;
    case "not_fired": return `${e.transition} not fired: ${describeBlocked({ blocked: e.reason })}`;
    default: return `${e.kind} ${value(e)}`;
  }
}

async function drawRecord() {
  const p = new URLSearchParams();
  const put = (k, v) => { if (v && v.trim()) p.set(k, v.trim().replace(/^#/, "")); };
  put("q", $("#search").value); put("kind", $("#kind").value); put("token", $("#f-token").value);
  put("mission", $("#f-mission").value); put("from", $("#f-from").value); put("to", $("#f-to").value);
  p.set("limit", "300");
  const r = await api(`/api/events?${p}`);
  $("#events-total").textContent = `(${r.total} matching${r.total > r.events.length ? `, newest ${r.events.length} shown` : ""})`;
  $("#events").replaceChildren(...(r.events.length ? r.events.map((e) => el("div", { class: "event", "data-seq": String(e.seq), "data-kind": e.kind, text: `${num(e.t, 2)} s  ${eventText(e)}` })) : [el("p", { class: "hint", text: "no event matches" })]));
  $("#decisions").replaceChildren(...(r.decisions.length ? r.decisions.map((d) => el("div", { class: "event", text: decisionText(d) })) : [el("p", { class: "hint", text: "none" })]));
  $("#safety").replaceChildren(...(r.safety.length ? r.safety.map((a) => el("div", { class: `alert ${a.level}`, text: `${secs(a.t)} ${a.vehicle} ${a.action} (${a.channel}${a.cause ? `: ${a.cause}` : ""})` })) : [el("p", { class: "hint", text: "none reported" })]));
  const ms = await api("/api/missions");
  $("#missions").replaceChildren(...ms.map((m) => el("div", { class: "mission" }, el("b", { text: m.mission_id }), evidenceTree(m.evidence))));
}
let typing = null;
$("#record-filter").addEventListener("input", () => { clearTimeout(typing); typing = setTimeout(drawRecord, 200); });
$("#record-filter").addEventListener("submit", (ev) => { ev.preventDefault(); drawRecord(); });

// Already logged in (a reload)?
api("/api/session").then(loggedIn).catch(() => {});

// The Guarded Swarms console: reads the live node through /api, redraws on every change the
// server announces over /api/stream. Everything is drawn here (SVG); nothing is fetched from
// outside this server.
"use strict";

const S = { csrf: null, role: null, view: "net", net: null, place: null, transition: null, stream: null };
const $ = (sel) => document.querySelector(sel);
const el = (tag, attrs = {}, ...kids) => {
  const svg = ["svg", "g", "circle", "rect", "line", "path", "text", "polygon", "defs", "marker", "title"].includes(tag);
  const e = svg ? document.createElementNS("http://www.w3.org/2000/svg", tag) : document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "onclick") e.addEventListener("click", v);
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const k of kids) if (k !== null && k !== undefined) e.append(k);
  return e;
};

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

function openStream() {
  if (S.stream) S.stream.close();
  S.stream = new EventSource("/api/stream");
  let pending = false;
  S.stream.addEventListener("change", () => {
    $("#status").textContent = "live"; $("#status").className = "live";
    if (pending) return;
    pending = true;
    setTimeout(() => { pending = false; refresh(); }, 150);
  });
  S.stream.onerror = () => { $("#status").textContent = "reconnecting"; $("#status").className = ""; };
}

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
    $("#clock").textContent = `t = ${st.now.toFixed(1)} s · store head ${st.head}`;
    $("#queue-count").textContent = st.awaiting ? `(${st.awaiting})` : "";
    if (S.view === "net") drawNet(st);
    if (S.view === "places") await drawPlace();
    if (S.view === "transitions") await drawTransition();
    if (S.view === "map") await drawMap();
    if (S.view === "queue") await drawQueue();
    if (S.view === "record") await drawRecord();
  } catch (e) {
    if (e.status === 401) location.reload();
  }
}

function fillSelects() {
  const ps = $("#place-select"), ts = $("#transition-select");
  ps.replaceChildren(...S.net.places.map((p) => el("option", { value: p.name, text: p.name })));
  ts.replaceChildren(...S.net.transitions.map((t) => el("option", { value: t.name, text: t.name })));
  ps.onchange = () => { S.place = ps.value; drawPlace(); };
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
    g.append(el("g", { class: "place" + (n ? " marked" : ""), "data-name": p.name, transform: `translate(${at[0]},${at[1]})`, onclick: () => { S.place = p.name; $("#place-select").value = p.name; show("places"); } },
      el("title", { text: p.doc }), el("circle", { r: "14" }), el("text", { "text-anchor": "middle", y: "4", text: String(n) }),
      el("text", { "text-anchor": "middle", y: "28", text: p.name })));
  }
  for (const t of S.net.transitions) {
    const at = pos["t:" + t.name]; if (!at) continue;
    g.append(el("g", { class: "transition" + (t.name === last ? " last-fired" : ""), "data-name": t.name, transform: `translate(${at[0]},${at[1]})`, onclick: () => { S.transition = t.name; $("#transition-select").value = t.name; show("transitions"); } },
      el("rect", { x: "-5", y: "-16", width: "10", height: "32" }), el("text", { "text-anchor": "middle", y: "-20", text: t.name.split("_")[0] })));
  }
  svg.replaceChildren(defs, g);
}

function evidenceTree(ev) {
  if (!ev) return el("p", { text: "no evidence" });
  const t = ev.token;
  const how = ev.origin === "fired" ? `by ${ev.transition}` : `input from ${t.source}`;
  const payload = Object.entries(t.payload || {}).map(([k, v]) => `${k}=${typeof v === "object" ? JSON.stringify(v) : v}`).join(", ");
  return el("ul", {}, el("li", {}, el("b", { text: `${t.label} #${t.id}` }), ` ${how} at ${t.t.toFixed(2)} s (conf ${t.confidence.toFixed(2)}) `,
    el("span", { class: "hint", text: payload }), ...(ev.from || []).map(evidenceTree)));
}

async function showEvidence(id, into) {
  try { into.replaceChildren(el("h4", { text: `Provenance of #${id}` }), evidenceTree(await api(`/api/tokens/${id}/evidence`))); }
  catch (e) { into.textContent = e.message; }
}

async function drawPlace() {
  if (!S.place) return;
  const p = await api(`/api/places/${encodeURIComponent(S.place)}`);
  const st = await api("/api/state");
  const rows = p.tokens.map((t) => {
    const left = Math.max(0, t.expiry - st.now), frac = t.ttl > 0 ? left / t.ttl : 0;
    return el("tr", { class: "token", "data-id": String(t.id), onclick: () => showEvidence(t.id, $("#place-evidence")) },
      el("td", { text: `#${t.id}` }), el("td", { text: t.label }), el("td", { text: t.source }), el("td", { text: t.confidence.toFixed(2) }),
      el("td", {}, el("span", { class: "ttlbox" }, el("span", { class: "ttl", style: `width:${(frac * 120).toFixed(0)}px` })), ` ${left.toFixed(1)} s left`),
      el("td", { text: t.provenance.map((x) => "#" + x).join(" ") }));
  });
  $("#place-tokens").replaceChildren(el("table", {}, el("tr", {}, ...["token", "label", "source", "conf", "TTL", "provenance"].map((h) => el("th", { text: h }))), ...rows),
    rows.length ? el("p", { class: "hint", text: "Click a token for its provenance." }) : el("p", { class: "hint", text: "No live token." }));
  // Over time: one bar per token this place ever held, from its time to its expiry.
  const svg = $("#place-history"), h = p.history;
  const t1 = Math.max(st.now, ...h.map((x) => Math.min(x.expiry, st.now + 60))), t0 = Math.min(0, ...h.map((x) => x.t));
  const X = (t) => 10 + ((t - t0) / Math.max(1, t1 - t0)) * 980;
  svg.setAttribute("viewBox", `0 0 1000 ${Math.max(60, 20 + h.length * 14)}`);
  svg.replaceChildren(el("line", { x1: X(st.now), x2: X(st.now), y1: 0, y2: 2000, stroke: "#d9480f" }),
    ...h.map((x, i) => el("g", { onclick: () => showEvidence(x.id, $("#place-evidence")) },
      el("rect", { x: X(x.t), y: 10 + i * 14, width: Math.max(2, X(Math.min(x.expiry, t1)) - X(x.t)), height: 10, fill: "#4a90d9" }),
      el("text", { x: X(x.t) + 3, y: 19 + i * 14, text: `#${x.id} ${x.label}`, fill: "#fff" }))));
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
    default: return JSON.stringify(b);
  }
}

async function drawTransition() {
  if (!S.transition) return;
  const t = await api(`/api/transitions/${encodeURIComponent(S.transition)}`);
  $("#transition-detail").replaceChildren(
    el("p", { text: t.doc }),
    el("table", {},
      el("tr", {}, el("th", { text: "guard" }), el("td", { text: t.guard || "(none)" })),
      el("tr", {}, el("th", { text: "window" }), el("td", { text: t.window ? `${t.window.rule} ≤ ${t.window.bound_s} s` : "(none)" })),
      el("tr", {}, el("th", { text: "inputs / reads / inhibitors" }), el("td", { text: `${t.inputs.join(", ")} / ${t.reads.join(", ") || "-"} / ${t.inhibitors.join(", ") || "-"}` })),
      el("tr", {}, el("th", { text: "why not enabled now" }), el("td", { id: "why-not", text: describeBlocked(t.why_not) }))),
    el("h4", { text: "Recent firings" }),
    ...(t.recent.length ? t.recent.map((f) => el("div", { class: "event", text: `${f.t.toFixed(2)} s firing ${f.firing}: bound ${f.bound.map((b) => `${b.label} #${b.token}`).join(", ")} → ${f.produced.map((p) => `${p.token.label} #${p.token.id}`).join(", ")}` })) : [el("p", { class: "hint", text: "not fired yet" })]));
}

async function drawMap() {
  const m = await api("/api/map");
  const svg = $("#map-svg");
  const Y = (n) => -n; // north up
  const kids = [
    el("rect", { x: -8000, y: Y(9000), width: 16000, height: 9000, fill: "#cfe3f5" }),
    el("rect", { x: -8000, y: 0, width: 16000, height: 3000, fill: "#efe6cf" }),
    el("line", { x1: -8000, y1: 0, x2: 8000, y2: 0, stroke: "#7a6a3a", "stroke-width": 12 }),
  ];
  for (const z of m.zones || []) {
    kids.push(el("polygon", { class: "zone", points: z.polygon.map(([e, n]) => `${e},${Y(n)}`).join(" "), fill: z.kind === "no_engagement" ? "rgba(201,42,42,.18)" : "rgba(230,180,0,.2)", stroke: "#a33" }, el("title", { text: `${z.name} (${z.kind})` })));
    const [e, n] = z.polygon[0];
    kids.push(el("text", { x: e + 40, y: Y(n) - 60, "font-size": "110", fill: "#733", text: z.name }));
  }
  for (const s of m.sensors) kids.push(el("polygon", { points: `${s.pos[0]},${Y(s.pos[1]) - 90} ${s.pos[0] - 70},${Y(s.pos[1]) + 50} ${s.pos[0] + 70},${Y(s.pos[1]) + 50}`, fill: "#16324f" }, el("title", { text: s.name })));
  // Coloured by what the net made of a track (its declared roles), whatever its labels.
  const colour = { mission: "#d9480f", subject: "#c92a2a", evidence: "#e67700", observation: "#1971c2", lost: "#868e96" };
  for (const t of m.tracks) {
    kids.push(el("g", { class: "track", "data-track": t.track }, el("circle", { cx: t.pos[0], cy: Y(t.pos[1]), r: 70, fill: colour[t.stage] || "#555" }),
      el("text", { x: t.pos[0] + 100, y: Y(t.pos[1]) + 40, "font-size": "130", text: `${t.track}: ${t.interpretation}` })));
  }
  const base = {};
  for (const v of m.vehicles) base[v.id] = v.base;
  for (const k of m.tasks) {
    const b = base[k.vehicle]; if (!b || !k.to) continue;
    kids.push(el("line", { class: "task", x1: b[0], y1: Y(b[1]), x2: k.to[0], y2: Y(k.to[1]), stroke: "#2d8a4e", "stroke-width": 20, "stroke-dasharray": "60 40" }, el("title", { text: `${k.vehicle}: ${k.label} ${k.role || k.command} for ${k.mission_id}` })));
  }
  for (const [i, v] of m.vehicles.entries()) {
    const tasks = m.tasks.filter((k) => k.vehicle === v.id);
    kids.push(el("g", { class: "vehicle", "data-vehicle": v.id }, el("rect", { x: v.base[0] - 60, y: Y(v.base[1]) - 60, width: 120, height: 120, fill: v.kind === "uav" ? "#2d8a4e" : "#5f3dc4" }),
      el("text", { x: v.base[0] - 120, y: Y(v.base[1]) + 220 + i * 150, "font-size": "120", text: `${v.id}${tasks.length ? " · " + (tasks[0].role || tasks[0].command) : ""}` })));
  }
  svg.replaceChildren(...kids);
  $("#map-legend").textContent = `${m.frame}. Tracks: blue observed only, orange fused evidence, red awaiting a decision, dark orange a mission, grey lost. Green squares UAVs, purple UGVs; dashed lines their tasks. Shaded: no-engagement zone and civilian corridor.`;
}

async function drawQueue() {
  const q = await api("/api/queue");
  const items = q.map((t) => {
    const ev = el("div", { class: "evidence", hidden: "" }, evidenceTree(t.evidence));
    const reason = el("input", { class: "reason", placeholder: "reason (required)", size: "50" });
    const out = $("#decision-result");
    const decide = async (decision) => {
      out.className = "result"; out.textContent = "…";
      try {
        const r = await api(`/api/queue/${t.id}/decision`, { method: "POST", body: JSON.stringify({ decision, reason: reason.value }) });
        out.className = "result ok";
        out.textContent = `${r.decision} signed by ${r.user} (${r.key})` + (r.missions.length ? `: mission ${r.missions.join(", ")} released and dispatched` : "");
        refresh();
      } catch (e) { out.className = "result error"; out.textContent = e.message; }
    };
    const done = t.decisions.map((d) => el("p", { class: "hint", text: `${d.decision} by ${d.user} at ${d.t.toFixed(1)} s: ${d.reason}` }));
    return el("div", { class: "threat", "data-id": String(t.id) },
      el("h4", { text: `${t.label} #${t.id} — target ${t.target} (confidence ${t.confidence.toFixed(2)}, expires at ${t.expiry.toFixed(0)} s)` }),
      el("button", { class: "evidence-toggle", onclick: () => { ev.hidden = !ev.hidden; } , text: "Evidence" }), ev, ...done,
      S.role === "operator" ? el("div", {}, reason, el("button", { class: "approve", onclick: () => decide("approve"), text: "Approve" }), el("button", { class: "deny", onclick: () => decide("deny"), text: "Deny" })) : el("p", { class: "hint", text: "viewers cannot authorise" }));
  });
  // Keep what the operator is typing: redraw only when the set of threats changes.
  const ids = q.map((t) => t.id).join(",");
  if ($("#queue").dataset.ids !== ids || !q.length) {
    $("#queue").dataset.ids = ids;
    $("#queue").replaceChildren(...(items.length ? items : [el("p", { class: "hint", text: "Nothing awaits authorisation." })]));
  }
  const ms = await api("/api/missions");
  $("#queue-missions").replaceChildren(...ms.map((m) => el("div", { class: "mission", "data-mission": m.mission_id }, el("b", { text: `${m.mission_id}` }), ` authorised by ${m.authorised_by} at ${m.t.toFixed(1)} s`)));
}

async function drawRecord() {
  const q = encodeURIComponent($("#search").value), k = encodeURIComponent($("#kind").value);
  const r = await api(`/api/events?q=${q}&kind=${k}&limit=300`);
  $("#events-total").textContent = `(${r.total})`;
  $("#events").replaceChildren(...r.events.slice().reverse().map((e) => el("div", { class: "event", text: `${e.t.toFixed(3)} ${e.kind} ${e.transition || (e.token && e.token.label) || e.label || e.reason || ""}` })));
  $("#decisions").replaceChildren(...(r.decisions.length ? r.decisions.map((d) => el("div", { class: "event", text: `${d.t.toFixed(1)} s ${d.user} ${d.decision} #${d.threat} (${d.target}) with key ${d.key}: ${d.reason}${d.refused ? " — REFUSED: " + d.refused : ""}` })) : [el("p", { class: "hint", text: "none" })]));
  $("#safety").replaceChildren(...(r.safety.length ? r.safety.map((s) => el("div", { class: "event", text: JSON.stringify(s) })) : [el("p", { class: "hint", text: "none reported" })]));
  const ms = await api("/api/missions");
  $("#missions").replaceChildren(...ms.map((m) => el("div", { class: "mission" }, el("b", { text: m.mission_id }), evidenceTree(m.evidence))));
}
$("#search").addEventListener("input", () => drawRecord());
$("#kind").addEventListener("change", () => drawRecord());

// Already logged in (a reload)?
api("/api/session").then(loggedIn).catch(() => {});

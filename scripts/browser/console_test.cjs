// The console in headless Chromium (Debian's, driven by playwright-core; both installed by
// scripts/setup-browser), against a console whose uav-1 controller is compromised: the track
// table lists the boat; a ConfirmedThreat appears with a running countdown, its evidence's
// age, the zone check and what approval will dispatch; Approve asks for a confirmation and
// only then releases the mission; uav-1's board cuts it and the map and alerts show CUT; the
// record's search and kind filter narrow the events. Then: an unauthenticated approve is
// refused, and a viewer cannot approve. Screenshots of every view.
//   node scripts/browser/console_test.cjs URL OUTDIR OPERATOR:PASSWORD VIEWER:PASSWORD
"use strict";
const path = require("path");
const fs = require("fs");
const { launch, login: signIn } = require("./chromium.cjs");

const [url, out, op, viewer] = process.argv.slice(2);
const [opUser, opPass] = op.split(":");
const [vUser, vPass] = viewer.split(":");
fs.mkdirSync(out, { recursive: true });
const step = (what) => console.log(`ok ${what}`);

const login = (page, user, pass) => signIn(page, url, user, pass);

(async () => {
  const browser = await launch();
  try {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    const page = await ctx.newPage();
    const csp = [];
    page.on("console", (m) => { if (/Content Security Policy|Refused to/.test(m.text())) csp.push(m.text()); });
    await page.goto(url);
    if (await page.isVisible("#tabs")) throw new Error("tabs show before log-in");
    await page.screenshot({ path: path.join(out, "01-login.png") });
    await login(page, opUser, opPass);
    step("logged in as operator");

    // The picture: every sensor track in the table, the boat (never a threat) included.
    await page.waitForSelector('#track-table tr[data-track="trk-18"]', { timeout: 20000 });
    const boat = await page.textContent('#track-table tr[data-track="trk-18"]');
    if (!/RadarTrack/.test(boat) || !/radar\/coastal-1/.test(boat)) throw new Error(`boat row: ${boat}`);
    await page.waitForSelector("#map-svg .scale");
    await page.screenshot({ path: path.join(out, "02-picture.png") });
    step(`track table lists the boat: ${boat}`);

    await page.click("nav button[data-view=net]");
    await page.waitForSelector("#net-svg g.place");
    await page.waitForSelector("#net-svg g.transition.last-fired", { timeout: 20000 });
    await page.screenshot({ path: path.join(out, "03-net.png") });
    step("net view with live counts and the last firing");

    await page.click("nav button[data-view=queue]");
    const threat = await page.waitForSelector(".threat", { timeout: 30000 });
    const id = await threat.getAttribute("data-id");
    step(`ConfirmedThreat #${id} awaits authorisation`);
    await page.waitForFunction(() => /\d+ s left/.test(document.querySelector(".threat .countdown").textContent), null, { timeout: 5000 });
    await page.waitForFunction(() => / ago \(last report at \d+ s\)/.test(document.querySelector(".threat .evidence-age").textContent), null, { timeout: 5000 });
    const countdown = await page.textContent(".threat .countdown");
    await page.waitForTimeout(2200);
    const later = await page.textContent(".threat .countdown");
    if (parseInt(later) >= parseInt(countdown)) throw new Error(`the countdown does not run: ${countdown} then ${later}`);
    const zone = await page.textContent(".threat .check");
    if (!/outside every restricted zone/.test(zone)) throw new Error(`zone check: ${zone}`);
    const preview = await page.textContent(".threat .preview");
    if (!/UavTask|UgvTask|InterceptMission/.test(preview)) throw new Error(`preview: ${preview}`);
    await page.click(".threat .evidence-toggle");
    const evidence = await page.textContent(".threat .evidence");
    for (const w of ["ConfirmedThreat", "CandidateTarget", "RadarTrack", "RfDetection", "EoDetection"]) {
      if (!evidence.includes(w)) throw new Error(`evidence lacks ${w}: ${evidence}`);
    }
    if (/\$pos/.test(evidence)) throw new Error(`raw positions in the evidence: ${evidence}`);
    await page.screenshot({ path: path.join(out, "04-queue-evidence.png") });
    step(`countdown ${countdown} → ${later}, evidence age, zone check, preview: ${preview}`);

    await page.fill(".threat .reason", "ROE 3.2: hostile small UAV approaching harbour");
    await page.click(".threat .approve");
    await page.waitForSelector(".threat .confirm:not([hidden])", { timeout: 5000 });
    await page.waitForTimeout(500);
    const before = await page.evaluate(async () => (await (await fetch("/api/missions")).json()).length);
    if (before !== 0) throw new Error(`a mission before the confirmation: ${before}`);
    await page.screenshot({ path: path.join(out, "05-confirm.png") });
    step("Approve asks for confirmation, and nothing is released before it");
    await page.click(".threat .confirm-approve");
    await page.waitForSelector("#decision-result.ok", { timeout: 10000 });
    const result = await page.textContent("#decision-result");
    if (!/mission M-trk-17-\d+ released/.test(result)) throw new Error(`approval: ${result}`);
    await page.waitForSelector("#queue-missions .mission", { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "06-approved.png") });
    step(`approved after confirmation: ${result}`);

    await page.click("nav button[data-view=places]");
    await page.selectOption("#place-select", "uav_command");
    await page.waitForFunction(() => document.querySelectorAll("#place-tokens tr.token").length === 2, null, { timeout: 10000 });
    await page.click("#place-tokens tr.token");
    await page.waitForFunction(() => document.querySelector("#place-evidence").textContent.includes("InterceptMission"), null, { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "07-place-inspector.png") });
    await page.selectOption("#place-select", "radar_obs");
    await page.waitForFunction(() => document.querySelector("#place-evidence").childElementCount === 0, null, { timeout: 5000 });
    step("the dispatched commands, with TTL bars and provenance; another place clears the provenance");

    await page.click("nav button[data-view=transitions]");
    await page.selectOption("#transition-select", "t3_candidate_target");
    await page.waitForFunction(() => (document.querySelector("#why-not") || {}).textContent && document.querySelector("#why-not").textContent.includes("missing token"), null, { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "08-transition-inspector.png") });
    step("transition inspector says why t3 is not enabled");

    // uav-1's controller attacks its motors (the console runs with the compromised-worker
    // fault): its board cuts it, and the picture says so on the vehicle and in the alerts.
    await page.click("nav button[data-view=map]");
    await page.waitForSelector('#map-svg .vehicle[data-vehicle="uav-1"][data-mode="CUT"]', { timeout: 20000 });
    await page.waitForSelector('#alerts .alert.alarm[data-vehicle="uav-1"][data-action="CUT"]', { timeout: 5000 });
    const label = await page.textContent('#map-svg .vehicle[data-vehicle="uav-1"]');
    if (/GUIDED|intercept/i.test(label)) throw new Error(`a cut UAV still shows as tasked: ${label}`);
    await page.waitForSelector("#map-svg .task", { timeout: 10000 });
    // uav-2 flies its task: its square leaves its base (at least 50 m north) and its row says so.
    await page.waitForFunction(() => {
      const r = document.querySelector('#map-svg .vehicle[data-vehicle="uav-2"] rect');
      return r && Number(r.getAttribute("y")) < 190; // its base is at 300 m S: 240
    }, null, { timeout: 20000 });
    const uav2 = await page.textContent('#vehicles .vehicle-row[data-vehicle="uav-2"]');
    if (!/under way|on station/.test(uav2)) throw new Error(`uav-2: ${uav2}`);
    await page.screenshot({ path: path.join(out, "09-map-cut.png") });
    step(`uav-1 shows CUT on the map and in the alerts: ${label}; uav-2 moves: ${uav2}`);

    await page.click("nav button[data-view=record]");
    await page.waitForFunction(() => document.querySelectorAll("#events .event").length > 0, null, { timeout: 10000 });
    const all = await page.textContent("#events-total");
    await page.fill("#search", "trk-18");
    await page.waitForFunction(() => document.querySelector("#events-total").textContent.includes("matching") && document.querySelectorAll("#events .event").length > 0 && [...document.querySelectorAll("#events .event")].every((e) => e.textContent.includes("trk-18")), null, { timeout: 10000 });
    const found = await page.textContent("#events-total");
    if (found === all) throw new Error(`the search did not narrow: ${all} then ${found}`);
    await page.selectOption("#kind", "fired");
    await page.fill("#search", "");
    await page.waitForFunction(() => document.querySelectorAll("#events .event").length > 0 && [...document.querySelectorAll("#events .event")].every((e) => e.dataset.kind === "fired"), null, { timeout: 10000 });
    await page.waitForFunction(() => document.querySelector("#decisions").textContent.includes("approve"), null, { timeout: 10000 });
    const decisions = await page.textContent("#decisions");
    if (!/admitted/.test(decisions) || !/[0-9a-f]{4}:[0-9a-f]{4}/.test(decisions)) throw new Error(`decisions: ${decisions}`);
    await page.waitForSelector("#missions .mission");
    await page.screenshot({ path: path.join(out, "10-record.png") });
    step(`record: all ${all}; "trk-18" ${found}; kind filter; the decision signed and admitted`);
    if (csp.length) throw new Error(`the page broke its own CSP: ${csp.join("; ")}`);

    // No session: refused.
    const anon = await browser.newContext();
    const r1 = await anon.request.post(`${url}api/queue/${id}/decision`, { data: { decision: "approve", reason: "x" } });
    if (r1.status() !== 401) throw new Error(`unauthenticated approve: ${r1.status()}`);
    step("an unauthenticated approve is refused (401)");

    // A viewer: no approve button, and the API refuses.
    const vctx = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    const vpage = await vctx.newPage();
    await login(vpage, vUser, vPass);
    await vpage.click("nav button[data-view=queue]");
    await vpage.waitForSelector("#queue-missions .mission", { timeout: 10000 });
    if (await vpage.$(".approve")) throw new Error("a viewer sees an approve button");
    const csrf = await vpage.evaluate(async () => (await (await fetch("/api/session")).json()).csrf);
    const r2 = await vpage.evaluate(async ([id, csrf]) => (await fetch(`/api/queue/${id}/decision`, { method: "POST", headers: { "Content-Type": "application/json", "X-CSRF-Token": csrf }, body: JSON.stringify({ decision: "approve", reason: "x" }) })).status, [id, csrf]);
    if (r2 !== 403) throw new Error(`viewer approve: ${r2}`);
    await vpage.screenshot({ path: path.join(out, "11-viewer.png") });
    step("a viewer cannot approve (403)");
    console.log("PASS");
  } finally {
    await browser.close();
  }
})().catch((e) => { console.error(`FAIL ${e.stack || e}`); process.exit(1); });

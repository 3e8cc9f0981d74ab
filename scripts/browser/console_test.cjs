// The console in headless Chromium (Debian's, driven by playwright-core; both installed by
// scripts/setup-browser): log in, watch a ConfirmedThreat appear, open its evidence, approve
// it, see the InterceptMission and the dispatched tasks; screenshots of every view. Then: an
// unauthenticated approve is refused, and a viewer cannot approve.
//   node scripts/browser/console_test.cjs URL OUTDIR OPERATOR:PASSWORD VIEWER:PASSWORD
"use strict";
const path = require("path");
const fs = require("fs");
const root = path.join(__dirname, "..", "..");
const { chromium } = require(path.join(root, ".browser", "node_modules", "playwright-core"));

const [url, out, op, viewer] = process.argv.slice(2);
const [opUser, opPass] = op.split(":");
const [vUser, vPass] = viewer.split(":");
fs.mkdirSync(out, { recursive: true });
const step = (what) => console.log(`ok ${what}`);

async function login(page, user, pass) {
  await page.goto(url);
  await page.fill("#user", user);
  await page.fill("#password", pass);
  await page.click("#login-button");
  await page.waitForSelector("#tabs:not([hidden])", { timeout: 10000 });
}

(async () => {
  // Nothing may leave the machine: every host name but the console's resolves to nothing
  // (no DNS query is made), and Chromium's own background traffic (component updates, sign-in,
  // metrics, safe browsing) is off. scripts/test's loopback check traces it.
  const offline = [
    "--no-sandbox",
    "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-domain-reliability",
    "--disable-client-side-phishing-detection",
    "--no-pings",
    "--no-first-run",
    "--disable-features=OptimizationHints,MediaRouter,DialMediaRouteProvider,AsyncDns,NetworkTimeServiceQuerying",
    "--force-webrtc-ip-handling-policy=disable_non_proxied_udp",
  ];
  const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || "/usr/bin/chromium", args: offline, headless: true });
  try {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    const page = await ctx.newPage();
    await page.goto(url);
    await page.screenshot({ path: path.join(out, "01-login.png") });
    await login(page, opUser, opPass);
    step("logged in as operator");
    await page.waitForSelector("#net-svg g.place");
    await page.waitForSelector("#net-svg g.transition.last-fired", { timeout: 20000 });
    await page.screenshot({ path: path.join(out, "02-net.png") });
    step("net view with live counts and the last firing");

    await page.click("nav button[data-view=queue]");
    const threat = await page.waitForSelector(".threat", { timeout: 30000 });
    const id = await threat.getAttribute("data-id");
    step(`ConfirmedThreat #${id} awaits authorisation`);
    await page.click(".threat .evidence-toggle");
    const evidence = await page.textContent(".threat .evidence");
    for (const w of ["ConfirmedThreat", "CandidateTarget", "RadarTrack", "RfDetection", "EoDetection"]) {
      if (!evidence.includes(w)) throw new Error(`evidence lacks ${w}: ${evidence}`);
    }
    await page.screenshot({ path: path.join(out, "03-queue-evidence.png") });
    step("evidence tree down to the sensor reports");

    await page.fill(".threat .reason", "ROE 3.2: hostile small UAV approaching harbour");
    await page.click(".threat .approve");
    await page.waitForSelector("#decision-result.ok", { timeout: 10000 });
    const result = await page.textContent("#decision-result");
    if (!/mission M-trk-17-\d+ released/.test(result)) throw new Error(`approval: ${result}`);
    await page.waitForSelector("#queue-missions .mission", { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "04-approved.png") });
    step(`approved: ${result}`);

    await page.click("nav button[data-view=places]");
    await page.selectOption("#place-select", "uav_command");
    await page.waitForFunction(() => document.querySelectorAll("#place-tokens tr.token").length === 2, null, { timeout: 10000 });
    await page.click("#place-tokens tr.token");
    await page.waitForFunction(() => document.querySelector("#place-evidence").textContent.includes("InterceptMission"), null, { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "05-place-inspector.png") });
    step("the dispatched commands, with TTL bars and provenance back to the mission");

    await page.click("nav button[data-view=transitions]");
    await page.selectOption("#transition-select", "t3_candidate_target");
    await page.waitForFunction(() => (document.querySelector("#why-not") || {}).textContent && document.querySelector("#why-not").textContent.includes("missing token"), null, { timeout: 10000 });
    await page.screenshot({ path: path.join(out, "06-transition-inspector.png") });
    step("transition inspector says why t3 is not enabled");

    await page.click("nav button[data-view=map]");
    await page.waitForSelector("#map-svg .track", { timeout: 10000 });
    await page.waitForSelector("#map-svg .task", { timeout: 10000 });
    const track = await page.textContent("#map-svg .track");
    if (!track.includes("InterceptMission")) throw new Error(`map track: ${track}`);
    await page.screenshot({ path: path.join(out, "07-map.png") });
    step("tactical map: the track's interpretation and the vehicles' tasks");

    await page.click("nav button[data-view=record]");
    await page.fill("#search", "t6_mission_release");
    await page.waitForFunction(() => document.querySelector("#decisions").textContent.includes("approve"), null, { timeout: 10000 });
    await page.waitForSelector("#missions .mission");
    await page.screenshot({ path: path.join(out, "08-record.png") });
    step("record: the decision, the mission explained");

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
    await vpage.screenshot({ path: path.join(out, "09-viewer.png") });
    step("a viewer cannot approve (403)");
    console.log("PASS");
  } finally {
    await browser.close();
  }
})().catch((e) => { console.error(`FAIL ${e.stack || e}`); process.exit(1); });

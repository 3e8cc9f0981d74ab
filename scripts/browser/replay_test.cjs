// The console replaying a recorded store (`gswarm serve --replay DB`) in headless Chromium:
// the scrubber moves the marking of the net view back and forth in engine time: after the
// mission was released, its place holds it; at 12 s, before any confirmation, it is empty
// and the CandidateTarget is there; forward again, the mission is back. Nothing can be
// decided in a replay.
//   node scripts/browser/replay_test.cjs URL OUTDIR OPERATOR:PASSWORD
"use strict";
const path = require("path");
const fs = require("fs");
const { launch } = require("./chromium.cjs");

const [url, out, op] = process.argv.slice(2);
const [user, pass] = op.split(":");
fs.mkdirSync(out, { recursive: true });
const step = (what) => console.log(`ok ${what}`);

(async () => {
  const browser = await launch();
  try {
    const page = await (await browser.newContext({ viewport: { width: 1400, height: 900 } })).newPage();
    await page.goto(url);
    await page.fill("#user", user);
    await page.fill("#password", pass);
    await page.click("#login-button");
    await page.waitForSelector("#replay-bar:not([hidden])", { timeout: 10000 });
    if (await page.isVisible("#controls")) throw new Error("live controls shown in a replay");
    await page.click("nav button[data-view=net]");
    await page.waitForSelector("#net-svg g.place");
    const missions = await page.evaluate(async () => (await (await fetch("/api/missions")).json()));
    if (!missions.length) throw new Error("the replayed store has no mission");
    const end = await page.$eval("#scrub", (x) => Number(x.max));
    const released = Math.min(missions[0].t + 0.5, end);
    const count = (place) => page.evaluate((p) => Number(document.querySelector(`#net-svg g.place[data-name="${p}"] text`).textContent), place);
    const scrub = async (t) => {
      await page.$eval("#scrub", (e, v) => { e.value = String(v); e.dispatchEvent(new Event("input")); }, t);
      try {
        await page.waitForFunction((v) => document.querySelector("#scrub-t").textContent.startsWith(`t = ${Number(v).toFixed(1)} s`), t, { timeout: 10000 });
      } catch (e) {
        throw new Error(`scrubbing to ${t}: the bar says "${await page.textContent("#scrub-t")}", the slider ${await page.$eval("#scrub", (x) => `${x.value} of ${x.max}`)}`);
      }
    };
    await scrub(released);
    const late = { mission: await count("uav_command"), candidate: await count("candidate_target") };
    if (late.mission < 1) throw new Error(`no mission at ${released} s: ${JSON.stringify(late)}`);
    await page.screenshot({ path: path.join(out, "12-replay-end.png") });
    step(`at ${released.toFixed(1)} s: ${JSON.stringify(late)}`);
    await scrub(12);
    const early = { mission: await count("uav_command"), candidate: await count("candidate_target") };
    if (early.mission !== 0 || early.candidate < 1) throw new Error(`at 12 s: ${JSON.stringify(early)}`);
    await page.screenshot({ path: path.join(out, "13-replay-early.png") });
    step(`back at 12 s: ${JSON.stringify(early)}`);
    await scrub(released);
    const again = await count("uav_command");
    if (again !== late.mission) throw new Error(`forward again: ${again} missions, was ${late.mission}`);
    step("forward again: the commands are back");
    const csrf = await page.evaluate(async () => (await (await fetch("/api/session")).json()).csrf);
    const refused = await page.evaluate(async (c) => (await fetch("/api/control", { method: "POST", headers: { "Content-Type": "application/json", "X-CSRF-Token": c }, body: JSON.stringify({ action: "step" }) })).status, csrf);
    if (refused !== 403) throw new Error(`a control in a replay: ${refused}`);
    step("a replay refuses controls (403)");
    console.log("PASS");
  } finally {
    await browser.close();
  }
})().catch((e) => { console.error(`FAIL ${e.stack || e}`); process.exit(1); });

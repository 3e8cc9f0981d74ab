// Governance in headless Chromium (issue 26), against a console fed the conflicting scenario:
// the operator sees the held conflict as a card naming the civilian traffic and its Remote ID,
// declares it spoofed (two steps) and the net forms the CandidateTarget; the engineer edits
// t3's guard in the transition inspector, checks it (diff, every property holds), signs and
// applies it, and sees the change with its diff; an edit that breaks a property shows its
// counterexample and cannot be applied. Screenshots of each step.
//   node scripts/browser/governance_test.cjs URL OUTDIR OPERATOR:PASSWORD ENGINEER:PASSWORD
"use strict";
const path = require("path");
const fs = require("fs");
const { launch, login: signIn } = require("./chromium.cjs");

const [url, out, op, eng] = process.argv.slice(2);
fs.mkdirSync(out, { recursive: true });
const step = (what) => console.log(`ok ${what}`);

const login = (page, who) => signIn(page, url, ...who.split(":"));

(async () => {
  const browser = await launch();
  try {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    // The operator resolves the conflict.
    const page = await ctx.newPage();
    await login(page, op);
    await page.click("nav button[data-view=queue]");
    const card = '.threat.conflict[data-label="HeldConflict"]';
    await page.waitForSelector(card, { timeout: 30000 });
    const against = await page.textContent(`${card} .held-against`);
    if (!/LikelyCivilianTraffic/.test(against) || !/FIN87astrdge12k8/.test(against)) throw new Error(`held against: ${against}`);
    step(`the conflict card names what it is held against: ${against}`);
    await page.fill(`${card} .reason`, "Remote ID declared spoofed: serial not registered for this area");
    await page.click(`${card} button.approve`);
    await page.waitForSelector(`${card} .confirm:not([hidden])`, { timeout: 5000 });
    const ask = await page.textContent(`${card} .confirm`);
    if (!/spoofed/.test(ask) || !/CandidateTarget/.test(ask)) throw new Error(`confirmation: ${ask}`);
    await page.screenshot({ path: path.join(out, "g1-conflict-confirm.png") });
    await page.click(`${card} .confirm-approve`);
    await page.waitForFunction(() => /CandidateTarget #/.test(document.querySelector("#decision-result").textContent), null, { timeout: 10000 });
    const result = await page.textContent("#decision-result");
    await page.screenshot({ path: path.join(out, "g2-conflict-resolved.png") });
    step(`resolved: ${result}`);
    await page.close();

    // The engineer edits t3 in the transition inspector (a browser of their own: the
    // operator's session is in the first one's cookies).
    const ectx = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    const ep = await ectx.newPage();
    await login(ep, eng);
    await ep.click("nav button[data-view=transitions]");
    await ep.selectOption("#transition-select", "t3_candidate_target");
    // The first transition's editor is drawn when the view opens: wait for t3's own, or the
    // edit lands in the editor the answer for t3 is about to replace.
    await ep.waitForSelector('#transition-edit[data-key^="t3_candidate_target@"] #edit-guard', { timeout: 10000 });
    const guard = await ep.inputValue("#edit-guard");
    await ep.fill("#edit-guard", guard.replace("<= 15.0", "<= 10.0"));
    await ep.click("#edit-check");
    // The check runs the verifier on the node's thread: wait for its answer, whichever it is.
    await ep.waitForSelector("#edit-result.ok, #edit-result.error", { timeout: 30000 });
    const checked = await ep.textContent("#edit-result");
    if (!(await ep.isVisible("#edit-result.ok"))) throw new Error(`the narrowed guard did not check: ${checked}`);
    const diff = await ep.textContent("#edit-diff");
    if (!/\+guard = .*<= 10\.0/.test(diff)) throw new Error(`diff: ${diff}`);
    if (await ep.isDisabled("#edit-apply")) throw new Error("apply stays disabled after a passing check");
    await ep.screenshot({ path: path.join(out, "g3-edit-checked.png") });
    step("a narrowed guard checks: diff shown, every property holds");
    await ep.fill("#edit-reason", "tighter bearing concordance after the RF receiver's recalibration");
    await ep.click("#edit-apply");
    await ep.waitForFunction(() => /version 1/.test(document.querySelector("#edit-result").textContent), null, { timeout: 20000 });
    await ep.waitForSelector('#net-changes .change[data-version="1"]', { timeout: 10000 });
    const change = await ep.textContent('#net-changes .change[data-version="1"]');
    if (!/engineer\/eng\.bruni/.test(change) || !/<= 10\.0/.test(change)) throw new Error(`change: ${change}`);
    await ep.screenshot({ path: path.join(out, "g4-edit-applied.png") });
    step(`applied and listed: ${change.slice(0, 120)}`);

    // An edit that breaks a property: t2 no longer tells Remote ID from a drone link.
    await ep.selectOption("#transition-select", "t2_rf_suspicious");
    await ep.waitForSelector('#transition-edit[data-key^="t2_rf_suspicious@"] #edit-guard', { timeout: 10000 });
    const g2 = await ep.inputValue("#edit-guard");
    await ep.fill("#edit-guard", g2.replace("!f.payload.remote_id && ", ""));
    await ep.click("#edit-check");
    await ep.waitForSelector("#edit-result.error", { timeout: 20000 });
    const refused = await ep.textContent("#edit-result");
    if (!/descends\(CandidateTarget, RfDetection, remote_id = true\)/.test(refused) || !/counterexample/.test(refused)) throw new Error(`refusal: ${refused}`);
    if (!(await ep.isDisabled("#edit-apply"))) throw new Error("a refused edit can be applied");
    await ep.screenshot({ path: path.join(out, "g5-edit-refused.png") });
    step("a breaking edit shows its counterexample and cannot be applied");
    console.log("PASS");
  } finally {
    await browser.close();
  }
})().catch((e) => { console.error(e); process.exit(1); });

// Headless Chromium for the console's browser tests (Debian's, driven by playwright-core; both
// installed by scripts/setup-browser), kept on this machine: every host name but the
// console's resolves to nothing (no DNS query is made), and Chromium's own background traffic
// (component updates, sign-in, metrics, safe browsing) is off. scripts/test's loopback check
// traces it.
"use strict";
const path = require("path");
const root = path.join(__dirname, "..", "..");
const { chromium } = require(path.join(root, ".browser", "node_modules", "playwright-core"));

const OFFLINE = [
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

exports.launch = () => chromium.launch({ executablePath: process.env.CHROMIUM || "/usr/bin/chromium", args: OFFLINE, headless: true });

// Signs in at the console at `url` as `user` and waits for its tabs: the one log-in every
// browser test goes through.
exports.login = async (page, url, user, pass) => {
  await page.goto(url);
  await page.fill("#user", user);
  await page.fill("#password", pass);
  await page.click("#login-button");
  await page.waitForSelector("#tabs:not([hidden])", { timeout: 10000 });
};

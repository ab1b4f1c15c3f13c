// node run.mjs URL SCREENSHOT.png: open the page in headless Chromium (software WebGL), print
// what Babylon.js loaded, save a screenshot; exit 1 if loading failed.
import { chromium } from "playwright-core";
const [url, shot] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  args: ["--headless", "--no-sandbox", "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
});
const page = await browser.newPage({ viewport: { width: 512, height: 256 } });
page.on("pageerror", (e) => console.log("page error:", e.message));
await page.goto(url);
await page.waitForFunction(() => window.result !== null, null, { timeout: 120000 });
const result = await page.evaluate(() => window.result);
console.log(JSON.stringify(result));
await page.screenshot({ path: shot });
await browser.close();
process.exit(result.ok ? 0 : 1);

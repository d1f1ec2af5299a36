// Screenshot of a running viewer for the docs: node web/tests/shot.mjs URL OUT.png [WIDTH HEIGHT]
// (Chromium flags as in browser.mjs.)
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, out, w = '1100', h = '620'] = process.argv.slice(2);
const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'polylight-chromium-'));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  viewport: { width: Number(w), height: Number(h) },
  args: ['--headless', '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run'],
});
const page = context.pages()[0] || (await context.newPage());
await page.goto(url);
await page.waitForFunction(() => window.polylight && window.polylight.state.frames >= 2, null, { timeout: 600000 });
await page.waitForTimeout(1500);
await page.screenshot({ path: out });
await context.close();
console.log(`wrote ${out}`);

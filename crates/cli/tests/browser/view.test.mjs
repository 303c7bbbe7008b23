// End-to-end test of `hdrtm view` in a real headless browser: Debian's Chromium driven by
// playwright-core (no browser download). Run by scripts/browser-test.sh, or by hand:
//
//   HDRTM_BIN=target/debug/hdrtm node crates/cli/tests/browser/view.test.mjs [INPUT]
//
// INPUT defaults to the bundled data/sample.exr, so the test needs no corpus.
//
// Writes a screenshot to target/browser-artifacts/ (HDRTM_DOCS_SCREENSHOT=path writes one
// more copy there). Prints 'N passed, N failed' and exits non-zero on a failure.
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { createInterface } from 'node:readline';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../../../..');
const bin = path.resolve(process.env.HDRTM_BIN || path.join(root, 'target/debug/hdrtm'));
const input = path.resolve(process.argv[2] || path.join(root, 'data/sample.exr'));
const artifacts = path.resolve(process.env.HDRTM_ARTIFACTS || path.join(root, 'target/browser-artifacts'));
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const WAIT = 30_000;

fs.mkdirSync(artifacts, { recursive: true });
const work = fs.mkdtempSync(path.join(os.tmpdir(), 'hdrtm-view-'));

let passed = 0, failed = 0;
async function step(name, fn) {
  const t0 = Date.now();
  try {
    await fn();
    passed++;
    console.log(`ok   ${name} (${Date.now() - t0} ms)`);
  } catch (e) {
    failed++;
    console.log(`FAIL ${name}: ${e && e.stack ? e.stack : e}`);
  }
}
function assert(cond, msg) {
  if (!cond) throw new Error(msg || 'assertion failed');
}

function startServer(extra = [], file = input) {
  return new Promise((resolve, reject) => {
    const child = spawn(bin, ['view', file, '--port', '0', ...extra], { cwd: work, stdio: ['ignore', 'pipe', 'pipe'] });
    let err = '';
    child.stderr.on('data', (d) => { err += d; });
    child.on('error', reject);
    child.on('exit', (code) => reject(new Error(`hdrtm view exited ${code}: ${err}`)));
    createInterface({ input: child.stdout }).once('line', (line) => resolve({ child, url: line.trim() }));
    setTimeout(() => reject(new Error(`no URL within ${WAIT} ms: ${err}`)), WAIT);
  });
}

// A digest of what the canvas shows: mean RGB of the left and right halves.
async function canvasDigest(page) {
  return page.evaluate(() => {
    const c = document.getElementById('canvas');
    const g = c.getContext('2d');
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const half = (x0, x1) => {
      const s = [0, 0, 0]; let n = 0;
      for (let y = 0; y < c.height; y += 4) for (let x = x0; x < x1; x += 4) {
        const i = (y * c.width + x) * 4;
        if (d[i + 3] === 0) continue;
        s[0] += d[i]; s[1] += d[i + 1]; s[2] += d[i + 2]; n++;
      }
      return { mean: s.map((v) => v / Math.max(1, n)), n };
    };
    const m = Math.floor(c.width / 2);
    return { left: half(0, m), right: half(m, c.width) };
  });
}

const previews = (page) => page.evaluate(() => window.hdrtmView.stats.previews);
async function waitPreviewAfter(page, n) {
  await page.waitForFunction((k) => window.hdrtmView.stats.previews > k, n, { timeout: WAIT });
  // Let the canvas repaint (one animation frame) and any follow-up request settle.
  await page.waitForFunction(() => !document.hidden, null, { timeout: WAIT });
  await page.waitForTimeout(150);
}

// A flat Radiance picture tagged with Display P3's primaries: a grey ramp on the left half,
// P3's pure green (0, 0.3, 0) on the right, which sRGB cannot show.
function writeP3Rgbe(file, w, h) {
  const head = `#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nPRIMARIES= 0.680 0.320 0.265 0.690 0.150 0.060 0.3127 0.3290\n\n-Y ${h} +X ${w}\n`;
  const px = Buffer.alloc(w * h * 4);
  const rgbe = (c) => {
    const m = Math.max(...c);
    if (m < 1e-32) return [0, 0, 0, 0];
    const e = Math.floor(Math.log2(m)) + 1;
    const sc = 256 / 2 ** e;
    return [...c.map((v) => Math.floor(v * sc)), e + 128];
  };
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const c = x < w / 2 ? Array(3).fill(10 ** ((2 * x) / (w / 2) - 1.5)) : [0, 0.3, 0];
      px.set(rgbe(c), (y * w + x) * 4);
    }
  }
  fs.writeFileSync(file, Buffer.concat([Buffer.from(head, 'latin1'), px]));
}

// The most saturated green the canvas holds, read back in Display P3: the smallest
// max(R, B) / G among pixels with G > 80 (0 for P3's pure green; sRGB's green is 0.3 in P3).
async function greenPurity(page) {
  return page.evaluate(() => {
    const c = document.getElementById('canvas');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height, { colorSpace: 'display-p3' }).data;
    let best = Infinity;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i + 1] > 80) best = Math.min(best, Math.max(d[i], d[i + 2]) / d[i + 1]);
    }
    return best;
  });
}

let server, server2, server3, browser;
try {
  assert(fs.existsSync(bin), `no binary at ${bin} (build it, or set HDRTM_BIN)`);
  assert(fs.existsSync(input), `no input at ${input}`);
  server = await startServer();
  console.log(`server: ${server.url.replace(/t=.*/, 't=…')}`);
  browser = await chromium.launch({
    executablePath: chromiumPath,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const page = await browser.newPage({ viewport: { width: 1280, height: 820 } });
  let consoleErrors = [];
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });

  await step('the page loads the image and the estimate', async () => {
    await page.goto(server.url);
    await page.waitForFunction(() => window.hdrtmView && window.hdrtmView.stats.ready && window.hdrtmView.stats.previews > 0, null, { timeout: WAIT });
    await page.waitForFunction(() => document.getElementById('estimate').rows.length > 5, null, { timeout: WAIT });
    await page.waitForTimeout(200);
    const d = await canvasDigest(page);
    assert(d.left.n > 100 && d.left.mean.some((v) => v > 10), `blank canvas ${JSON.stringify(d)}`);
    const est = await page.textContent('#estimate');
    assert(/Lwa/.test(est) && /Lwhite0/.test(est) && /samples/.test(est), est);
    assert((await page.textContent('#title')).includes(path.basename(input)));
  });

  await step('every parameter has a slider and a mark', async () => {
    const names = await page.$$eval('.param', (els) => els.map((e) => e.dataset.param));
    for (const p of ['display_adaptation', 'max_contrast', 'display_max', 'white_display', 'sample_fraction',
      'white_percentile', 'dark_adaptation_divisor', 'dark_white_divisor', 'log_offset', 'luminance_weights.0',
      'luminance_weights.1', 'luminance_weights.2', 'luminance_scale', 'saturation', 'adaptation', 'white']) {
      assert(names.includes(p), `no control for ${p}: ${names}`);
    }
    const marked = await page.$$eval('.param .mark', (els) => els.filter((e) => !e.hidden).length);
    assert(marked >= 16, `${marked} marks`);
  });

  let latency = [];
  await step('a slider moves: the image and the readouts change', async () => {
    const before = await canvasDigest(page);
    const estBefore = await page.textContent('#estimate');
    const n = await previews(page);
    await page.fill('.param[data-param="max_contrast"] input[type=range]', '150');
    await waitPreviewAfter(page, n);
    await page.waitForFunction((b) => document.getElementById('estimate').textContent !== b, estBefore, { timeout: WAIT });
    const after = await canvasDigest(page);
    assert(JSON.stringify(before) !== JSON.stringify(after), 'the canvas did not change');
    const v = await page.inputValue('.param[data-param="max_contrast"] input[type=number]');
    assert(Number(v) !== 100, `number field shows ${v}`);
    // A few more changes, for the latency figure.
    for (const x of ['300', '500', '700', '400']) {
      const k = await previews(page);
      await page.fill('.param[data-param="display_adaptation"] input[type=range]', x);
      await waitPreviewAfter(page, k);
    }
    latency = await page.evaluate(() => window.hdrtmView.stats.previewTimes);
    const cmd = await page.textContent('#command');
    assert(/--cmax/.test(cmd) && /--lda/.test(cmd), `command: ${cmd}`);
  });

  await step('the pointer readout shows world luminance and the display value', async () => {
    const box = await page.locator('#canvas').boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.move(box.x + box.width / 2 + 3, box.y + box.height / 2 + 2);
    await page.waitForFunction(() => /cd\/m²/.test(document.getElementById('readout').textContent), null, { timeout: WAIT });
    const t = await page.textContent('#readout');
    assert(/world [\d.e+-]+ cd\/m²/.test(t) && /sRGB \d+ \d+ \d+/.test(t), t);
  });

  await step('the operator switch lists every operator, unavailable ones disabled', async () => {
    const opts = await page.$$eval('#opA option', (os) => os.map((o) => ({ v: o.value, d: o.disabled, t: o.textContent })));
    assert(opts.length === 12, `${opts.length} operators (Operator::ALL has 12)`);
    for (const v of ['barladian2005-local', 'agx', 'khronos-pbr-neutral', 'aces2']) {
      assert(opts.some((o) => o.v === v && !o.d), `${v} listed and available`);
    }
    assert(opts[0].v === 'barladian2005' && !opts[0].d);
    for (const o of opts) if (o.d) assert(/not implemented/.test(o.t), o.t);
    for (const o of opts.filter((o) => !o.d && o.v !== 'barladian2005')) {
      const n = await previews(page);
      await page.selectOption('#opA', o.v);
      await waitPreviewAfter(page, n);
    }
    const n = await previews(page);
    await page.selectOption('#opA', 'barladian2005');
    if (opts.some((o) => !o.d && o.v !== 'barladian2005')) await waitPreviewAfter(page, n);
    assert((await page.inputValue('#opA')) === 'barladian2005');
  });

  await step('split view: B differs from A, the divider drags', async () => {
    await page.check('#split');
    await page.waitForFunction(() => !document.getElementById('divider').hidden, null, { timeout: WAIT });
    await page.check('#editB');
    const n = await previews(page);
    await page.fill('.param[data-param="saturation"] input[type=number]', '0');
    await page.press('.param[data-param="saturation"] input[type=number]', 'Enter');
    await waitPreviewAfter(page, n);
    // B's preview with saturation 0 has arrived (not an earlier one of B).
    await page.waitForFunction(() => {
      const r = window.hdrtmView.renders[1];
      return !r.loading && r.previewKey && r.previewKey.includes('saturation=0') && r.key === r.previewKey;
    }, null, { timeout: WAIT });
    await page.waitForTimeout(300);
    const d = await canvasDigest(page);
    const spread = (m) => Math.max(...m) - Math.min(...m);
    // Right half (B, saturation 0) is grey; the left (A) keeps its colour.
    assert(spread(d.right.mean) < 2, `B not grey: ${JSON.stringify(d.right)}`);
    assert(spread(d.left.mean) > spread(d.right.mean) + 2, `A not coloured: ${JSON.stringify(d)}`);
    const box = await page.locator('#divider').boundingBox();
    const vbox = await page.locator('#viewer').boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(vbox.x + vbox.width * 0.3, box.y + box.height / 2, { steps: 5 });
    await page.mouse.up();
    const f = await page.evaluate(() => window.hdrtmView.S.divider);
    assert(Math.abs(f - 0.3) < 0.03, `divider at ${f}`);
  });

  await step('false-colour overlay and zoom', async () => {
    const before = await canvasDigest(page);
    await page.check('#falseColour');
    await page.waitForFunction(() => {
      const r = window.hdrtmView.S;
      return r.falseColour;
    }, null, { timeout: WAIT });
    await page.waitForTimeout(1500);
    const after = await canvasDigest(page);
    assert(JSON.stringify(before) !== JSON.stringify(after), 'overlay did not change the canvas');
    await page.uncheck('#falseColour');
    const z0 = await page.textContent('#zoom');
    await page.click('#one');
    await page.waitForFunction((z) => document.getElementById('zoom').textContent !== z, z0, { timeout: WAIT });
    assert((await page.textContent('#zoom')).trim() === '100 %', await page.textContent('#zoom'));
    await page.click('#fit');
  });

  await step('export writes the file; copy command gives the command line', async () => {
    await page.fill('#exportName', 'memorial-view.png');
    await page.click('#export');
    await page.waitForFunction(() => /wrote|not written/.test(document.getElementById('exportStatus').textContent), null, { timeout: WAIT });
    const status = await page.textContent('#exportStatus');
    assert(/wrote/.test(status), status);
    const file = path.join(work, 'memorial-view.png');
    const bytes = fs.readFileSync(file);
    assert(bytes.subarray(1, 4).toString() === 'PNG', 'not a PNG');
    // The second export of the same name is refused without overwrite.
    await page.click('#export');
    await page.waitForFunction(() => /not written/.test(document.getElementById('exportStatus').textContent), null, { timeout: WAIT });
    // The refusal above is a 400 the browser logs; it is expected.
    consoleErrors = consoleErrors.filter((e) => !/status of 400/.test(e));
    await page.click('#copyCmd');
    await page.waitForFunction(() => /^hdrtm /.test(document.getElementById('command').textContent), null, { timeout: WAIT });
    const cmd = await page.textContent('#command');
    assert(cmd.includes('-o memorial-view.png') && cmd.includes('--saturation 0'), cmd);
  });

  await step('HDR preview shows the gain-map JPEG with its headroom', async () => {
    await page.selectOption('#hdrHeadroom', '2');
    await page.click('#hdrPreview');
    await page.waitForFunction(() => /headroom|no HDR preview/.test(document.getElementById('hdrInfo').textContent), null, { timeout: WAIT });
    const info = await page.textContent('#hdrInfo');
    assert(/^headroom 2\.00 stops/.test(info), info);
    const img = await page.evaluate(() => {
      const i = document.getElementById('hdrImg');
      return { w: i.naturalWidth, h: i.naturalHeight, visible: !document.getElementById('hdrOverlay').hidden };
    });
    const inp = await page.evaluate(() => window.hdrtmView.S.info.inputs[0]);
    assert(img.visible && img.w > 0 && img.h > 0, JSON.stringify(img));
    assert(Math.abs(img.w / img.h - inp.width / inp.height) < 0.02, `${JSON.stringify(img)} for ${inp.width}×${inp.height}`);
    await page.click('#hdrClose');
    assert(await page.evaluate(() => document.getElementById('hdrOverlay').hidden), 'overlay closed');
  });

  await step('zoomed to 1:1, full-resolution tiles replace a small preview', async () => {
    // A preview of at most 256 pixels, so that 1:1 needs the tiles.
    server2 = await startServer(['--preview-size', '256']);
    const p2 = await browser.newPage({ viewport: { width: 1400, height: 900 } });
    await p2.bringToFront();
    await p2.goto(server2.url);
    await p2.waitForFunction(() => window.hdrtmView && window.hdrtmView.stats.previews > 0, null, { timeout: WAIT });
    const info = await p2.evaluate(() => window.hdrtmView.S.info.inputs[0]);
    assert(info.preview_factor > 1, `preview factor ${info.preview_factor}`);
    await p2.click('#one');
    try {
      await p2.waitForFunction(() => window.hdrtmView.stats.tiles >= 2, null, { timeout: WAIT });
    } catch (e) {
      const st = await p2.evaluate(() => {
        const h = window.hdrtmView;
        const r = h.renders[0];
        return JSON.stringify({ view: h.S.view, tiles: h.stats.tiles, key: r.key, pk: r.previewKey, n: r.tiles.size, loads: r.tileLoads });
      });
      throw new Error(`${e.message}: ${st}`);
    }
    await p2.close();
    await page.bringToFront();
  });

  await step('a wide input keeps its colours on a Display P3 canvas', async () => {
    const p3 = path.join(work, 'p3.hdr');
    writeP3Rgbe(p3, 96, 48);
    server3 = await startServer([], p3);
    const purity = {};
    for (const space of ['display-p3', 'srgb']) {
      const p = await browser.newPage({ viewport: { width: 900, height: 700 } });
      await p.goto(`${server3.url}&canvas=${space}`);
      await p.waitForFunction(() => window.hdrtmView && window.hdrtmView.stats.previews > 0, null, { timeout: WAIT });
      await p.waitForTimeout(300);
      const got = await p.evaluate(() => window.hdrtmView.canvasSpace);
      assert(got === space, `canvas ${got} for ${space}`);
      assert((await p.textContent('#canvasSpace')).includes(space === 'srgb' ? 'sRGB' : 'Display P3'));
      purity[space] = await greenPurity(p);
      await p.close();
    }
    assert(purity['display-p3'] < 0.05, `P3 canvas: green impure (${purity['display-p3']})`);
    assert(purity.srgb > 0.15, `sRGB canvas: green purer than sRGB can be (${purity.srgb})`);
    await page.bringToFront();
  });

  await step('no errors in the page', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
  });

  // The screenshot: A (paper's defaults) against B (a lower contrast), histogram in view.
  await page.uncheck('#split').catch(() => {});
  await page.check('#split');
  await page.check('#editB');
  await page.fill('.param[data-param="saturation"] input[type=number]', '1');
  await page.press('.param[data-param="saturation"] input[type=number]', 'Enter');
  await page.fill('.param[data-param="max_contrast"] input[type=number]', '30');
  await page.press('.param[data-param="max_contrast"] input[type=number]', 'Enter');
  await page.check('#editA');
  await page.click('#resetAll');
  await page.evaluate(() => {
    window.hdrtmView.S.divider = 0.5;
    document.getElementById('side').scrollTop = 0;
    document.activeElement.blur();
  });
  await page.mouse.move(700, 500);
  await page.waitForTimeout(2500);
  // The picture goes into the README: the copied command names the input by its file name,
  // not by this machine's path to it.
  await page.evaluate((name) => {
    const c = document.getElementById('command');
    c.textContent = c.textContent.split(' ').map((w) => (w.endsWith(`/${name}`) ? name : w)).join(' ');
  }, path.basename(input));
  const shot = path.join(artifacts, 'view.png');
  await page.screenshot({ path: shot });
  console.log(`screenshot: ${shot}`);
  if (process.env.HDRTM_DOCS_SCREENSHOT) fs.copyFileSync(shot, process.env.HDRTM_DOCS_SCREENSHOT);
  if (latency.length) {
    const s = [...latency].sort((a, b) => a - b);
    console.log(`preview latency in the browser (change → image decoded), ms: median ${s[Math.floor(s.length / 2)].toFixed(0)}, all ${latency.map((x) => x.toFixed(0)).join(' ')}`);
  }
} catch (e) {
  failed++;
  console.log(`FAIL setup: ${e && e.stack ? e.stack : e}`);
} finally {
  if (browser) await browser.close().catch(() => {});
  for (const s of [server, server2, server3]) {
    if (!s) continue;
    s.child.removeAllListeners('exit');
    s.child.kill('SIGINT');
  }
  fs.rmSync(work, { recursive: true, force: true });
}
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);

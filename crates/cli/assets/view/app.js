// hdrtm view: the page. Plain JavaScript, no build step, no dependencies.
'use strict';

const TOKEN = new URLSearchParams(location.search).get('t') || '';
const $ = (id) => document.getElementById(id);

// Slider ranges of the parameters; `est` names the estimate field marked on the slider.
const SPEC = {
  display_adaptation: { label: 'Lda', unit: 'cd/m²', min: 1, max: 300, log: true },
  max_contrast: { label: 'Cmax', unit: '', min: 1, max: 1000, log: true },
  display_max: { label: 'Ldmax', unit: 'cd/m²', min: 10, max: 1000, log: true },
  white_display: { label: 'Ldwt', unit: 'white display value', min: 0.5, max: 1 },
  sample_fraction: { label: 'sample fraction', unit: '', min: 1e-4, max: 1, log: true },
  white_percentile: { label: 'white percentile', unit: '', min: 50, max: 100 },
  dark_adaptation_divisor: { label: 'dark divisor a', unit: 'Lt = Lwa/a', min: 1, max: 1000, log: true },
  dark_white_divisor: { label: 'dark divisor b', unit: 'Lt = Lwhite0/b', min: 1, max: 10000, log: true },
  log_offset: { label: 'log offset', unit: 'cd/m²', min: 1e-8, max: 1e-2, log: true },
  luminance_weights: { label: 'weights R,G,B', unit: 'eq. 5', min: 0.001, max: 1, weights: true },
  luminance_scale: { label: 'k', unit: 'cd/m² per unit', min: 1, max: 1e5, log: true, optional: true, est: 'luminance_scale' },
  saturation: { label: 'saturation s', unit: '', min: 0, max: 2 },
  adaptation: { label: 'Lwa (fixed)', unit: 'cd/m²', min: 1e-3, max: 1e5, log: true, optional: true, est: 'adaptation' },
  white: { label: 'Lwhite0 (fixed)', unit: 'cd/m²', min: 1e-2, max: 1e7, log: true, optional: true, est: 'white_initial' },
};
const STEPS = 1000;

const S = {
  info: null,
  img: 0,
  sides: [null, null], // {op, params: {name: string}}
  edit: 0,
  split: false,
  divider: 0.5, // fraction of the viewer width
  falseColour: false,
  fcOpacity: 0.7,
  temporal: null,
  view: { scale: 1, ox: 0, oy: 0 },
  analysis: null,
  sequence: null,
};
// What the test reads.
const stats = { tiles: 0, previews: 0, lastPreviewMs: null, lastServerMs: null, previewTimes: [], ready: false, errors: 0 };
window.hdrtmView = { S, stats };

function url(path, q) {
  return `${path}?t=${encodeURIComponent(TOKEN)}${q ? '&' + q : ''}`;
}

function showError(msg) {
  $('error').textContent = msg || '';
  if (msg) stats.errors++;
}

async function getJSON(path, q) {
  const r = await fetch(url(path, q));
  if (!r.ok) throw new Error(`${path}: ${r.status} ${await r.text()}`);
  return r.json();
}

// The query string of a side's settings: only what differs from the defaults.
function sideQuery(i, extra) {
  const s = S.sides[i];
  const d = S.info.defaults;
  const parts = [`img=${S.img}`, `op=${encodeURIComponent(s.op)}`];
  for (const [name] of S.info.flags) {
    const v = s.params[name];
    if (v !== d[name] && v !== '') parts.push(`${name}=${encodeURIComponent(v)}`);
  }
  if (S.info.sequence) {
    parts.push(`fps=${S.temporal.fps}`, `tau=${S.temporal.tau}`, `filter=${S.temporal.filter}`);
  }
  if (extra) parts.push(extra);
  return parts.join('&');
}

// ---- slider mapping ----
function toSlider(spec, v) {
  const t = spec.log ? Math.log(v / spec.min) / Math.log(spec.max / spec.min) : (v - spec.min) / (spec.max - spec.min);
  return Math.round(Math.min(1, Math.max(0, t)) * STEPS);
}
function fromSlider(spec, x) {
  const t = x / STEPS;
  const v = spec.log ? spec.min * Math.pow(spec.max / spec.min, t) : spec.min + t * (spec.max - spec.min);
  return Number(v.toPrecision(4));
}

// ---- parameters panel ----
const rows = {};

function buildParams() {
  const box = $('params');
  box.textContent = '';
  for (const [name, flag] of S.info.flags) {
    const spec = SPEC[name];
    if (!spec) continue;
    const subs = spec.weights ? [0, 1, 2] : [null];
    for (const sub of subs) {
      const key = sub === null ? name : `${name}.${sub}`;
      const div = document.createElement('div');
      div.className = 'param';
      div.dataset.param = key;
      const head = document.createElement('div');
      head.className = 'head';
      const label = document.createElement('span');
      label.className = 'name';
      label.textContent = sub === null ? spec.label : `weight ${'RGB'[sub]}`;
      const small = document.createElement('small');
      small.textContent = sub === null || sub === 0 ? ` ${spec.unit}` : '';
      label.title = `${name}: ${flag}${spec.unit ? ' (' + spec.unit + ')' : ''}`;
      label.appendChild(small);
      head.appendChild(label);
      let auto = null;
      if (spec.optional) {
        const l = document.createElement('label');
        auto = document.createElement('input');
        auto.type = 'checkbox';
        auto.className = 'auto';
        l.append(auto, 'auto');
        head.appendChild(l);
      }
      const num = document.createElement('input');
      num.type = 'number';
      num.step = 'any';
      num.name = key;
      const reset = document.createElement('button');
      reset.className = 'reset';
      reset.textContent = '↺';
      reset.title = 'reset to the default';
      head.append(num, reset);
      const track = document.createElement('div');
      track.className = 'track';
      const range = document.createElement('input');
      range.type = 'range';
      range.min = 0;
      range.max = STEPS;
      range.name = key;
      const mark = document.createElement('div');
      mark.className = 'mark';
      track.append(range, mark);
      div.append(head, track);
      box.appendChild(div);
      const row = { name, sub, spec, div, num, range, auto, mark, reset };
      rows[key] = row;
      range.addEventListener('input', () => setParam(row, String(fromSlider(spec, Number(range.value)))));
      num.addEventListener('change', () => setParam(row, num.value.trim()));
      reset.addEventListener('click', () => resetParam(row));
      if (auto) auto.addEventListener('change', () => {
        if (auto.checked) setParam(row, '');
        else setParam(row, String(estimateOf(row) ?? spec.min));
      });
    }
  }
}

function estimateOf(row) {
  const a = S.analysis;
  if (!a || !row.spec.est) return null;
  return row.spec.est === 'luminance_scale' ? a.luminance_scale : a.estimate[row.spec.est];
}

function paramValue(row, params) {
  const v = params[row.name];
  if (row.sub === null) return v;
  return v.split(',')[row.sub];
}

function setParam(row, v) {
  const p = S.sides[S.edit].params;
  if (row.sub === null) {
    p[row.name] = v;
  } else {
    const w = p[row.name].split(',');
    w[row.sub] = v;
    p[row.name] = w.join(',');
  }
  syncParams();
  changed();
}

function resetParam(row) {
  const d = S.info.defaults[row.name];
  const p = S.sides[S.edit].params;
  if (row.sub === null) p[row.name] = d;
  else {
    const w = p[row.name].split(',');
    w[row.sub] = d.split(',')[row.sub];
    p[row.name] = w.join(',');
  }
  syncParams();
  changed();
}

// Shows the edited side's values on the controls.
function syncParams() {
  const side = S.sides[S.edit];
  const barladian = side.op === 'barladian2005';
  for (const row of Object.values(rows)) {
    const v = paramValue(row, side.params);
    const isAuto = row.spec.optional && v === '';
    const shown = isAuto ? estimateOf(row) : Number(v);
    if (document.activeElement !== row.num) row.num.value = isAuto ? '' : v;
    row.num.placeholder = isAuto && shown != null ? `auto ${fmt(shown)}` : '';
    if (shown != null && isFinite(shown)) row.range.value = toSlider(row.spec, shown);
    if (row.auto) row.auto.checked = isAuto;
    row.div.classList.toggle('auto', isAuto);
    // A reference operator takes the luminance scale only (and the weights for it).
    row.div.classList.toggle('disabled', !barladian && row.name !== 'luminance_scale');
    const markAt = row.spec.est ? estimateOf(row) : Number(paramValue(row, S.info.defaults));
    if (markAt != null && isFinite(markAt)) {
      row.mark.hidden = false;
      row.mark.style.left = `${(toSlider(row.spec, markAt) / STEPS) * 100}%`;
      row.mark.title = row.spec.est ? `estimate ${fmt(markAt)}` : `default ${fmt(markAt)}`;
    } else row.mark.hidden = true;
  }
}

function fmt(v, digits = 4) {
  if (v === null || v === undefined) return '∞';
  if (typeof v !== 'number') return String(v);
  if (!isFinite(v)) return '∞';
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(2);
  return String(Number(v.toPrecision(digits)));
}

// ---- operators ----
function buildOperators() {
  for (const id of ['opA', 'opB']) {
    const sel = $(id);
    sel.textContent = '';
    for (const o of S.info.operators) {
      const opt = document.createElement('option');
      opt.value = o.name;
      opt.textContent = o.available ? o.name : `${o.name} (not implemented yet)`;
      opt.disabled = !o.available;
      opt.title = o.citation;
      sel.appendChild(opt);
    }
    const i = id === 'opA' ? 0 : 1;
    sel.addEventListener('change', () => {
      S.sides[i].op = sel.value;
      changed();
    });
  }
}

function syncOperators() {
  $('opA').value = S.sides[0].op;
  $('opB').value = S.sides[1].op;
  const op = S.info.operators.find((o) => o.name === S.sides[S.edit].op);
  $('opnote').textContent = op ? op.citation : '';
}

// ---- the viewer ----
const canvas = $('canvas');
// The canvas's colour space: Display P3 where the display reports that gamut and the browser
// has wide canvases (a wide input's colours then show), else sRGB; '&canvas=srgb' or
// '&canvas=display-p3' in the URL chooses. Previews and tiles come encoded (and tagged) in it.
const CANVAS_ASKED = (() => {
  const asked = new URLSearchParams(location.search).get('canvas');
  if (asked === 'srgb' || asked === 'display-p3') return asked;
  return window.matchMedia('(color-gamut: p3)').matches ? 'display-p3' : 'srgb';
})();
const ctx = canvas.getContext('2d', { colorSpace: CANVAS_ASKED });
const CANVAS_SPACE = (ctx.getContextAttributes && ctx.getContextAttributes().colorSpace) || 'srgb';
const SPACE_Q = `&space=${CANVAS_SPACE === 'display-p3' ? 'display-p3' : 'srgb'}`;
window.hdrtmView.canvasSpace = CANVAS_SPACE;
const renders = [newRender(), newRender(), newRender()]; // A, B, false colour
window.hdrtmView.renders = renders;

function newRender() {
  return { key: null, preview: null, previewKey: null, loading: false, tiles: new Map(), tileLoads: 0 };
}

function input() {
  return S.info.inputs[S.img];
}

function resize() {
  const r = canvas.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.max(1, Math.round(r.width * dpr));
  canvas.height = Math.max(1, Math.round(r.height * dpr));
  draw();
}

function fit() {
  const inp = input();
  const r = canvas.getBoundingClientRect();
  const s = Math.min(r.width / inp.width, r.height / inp.height);
  S.view.scale = s;
  S.view.ox = (r.width - inp.width * s) / 2;
  S.view.oy = (r.height - inp.height * s) / 2;
  draw();
}

function oneToOne(cx, cy) {
  zoomAt(1 / (window.devicePixelRatio || 1) / S.view.scale, cx, cy);
}

function zoomAt(f, cx, cy) {
  const r = canvas.getBoundingClientRect();
  if (cx === undefined) { cx = r.width / 2; cy = r.height / 2; }
  const v = S.view;
  const ns = Math.min(32, Math.max(0.01, v.scale * f));
  v.ox = cx - ((cx - v.ox) * ns) / v.scale;
  v.oy = cy - ((cy - v.oy) * ns) / v.scale;
  v.scale = ns;
  draw();
}

function renderQuery(i) {
  if (i === 2) return `${sideQuery(S.edit)}&mode=false`;
  return sideQuery(i);
}

// Requests what the view lacks; the newest settings win, one preview in flight per layer.
function refresh() {
  const layers = [0];
  if (S.split) layers.push(1);
  if (S.falseColour) layers.push(2);
  for (const i of layers) {
    const r = renders[i];
    const key = renderQuery(i);
    if (r.key !== key) {
      r.key = key;
      r.tiles.clear();
    }
    if (!r.loading && r.previewKey !== key) loadPreview(i, key);
  }
  draw();
}

async function loadPreview(i, key) {
  const r = renders[i];
  r.loading = true;
  const t0 = performance.now();
  try {
    const resp = await fetch(url('/api/preview', key + SPACE_Q));
    if (!resp.ok) throw new Error(await resp.text());
    const bmp = await createImageBitmap(await resp.blob());
    r.preview = bmp;
    r.previewKey = key;
    const ms = performance.now() - t0;
    if (i !== 2) {
      stats.previews++;
      stats.lastPreviewMs = ms;
      stats.lastServerMs = Number(resp.headers.get('X-Render-Ms'));
      stats.previewTimes.push(ms);
      $('timing').textContent = `preview ${bmp.width}×${bmp.height}: ${ms.toFixed(0)} ms (server ${stats.lastServerMs} ms)`;
    }
    showError('');
  } catch (e) {
    showError(String(e.message || e));
    r.previewKey = key; // don't retry a refused setting in a loop
  }
  r.loading = false;
  draw();
  if (r.key !== r.previewKey) loadPreview(i, r.key);
}

function loadTile(i, r, z, x, y, k) {
  r.tiles.set(k, 'loading');
  r.tileLoads++;
  const key = r.key;
  fetch(url('/api/tile', `${key}&z=${z}&x=${x}&y=${y}${SPACE_Q}`))
    .then((resp) => (resp.ok ? resp.blob() : Promise.reject(new Error('tile'))))
    .then((b) => createImageBitmap(b))
    .then((bmp) => { stats.tiles++; if (r.key === key) r.tiles.set(k, bmp); })
    .catch(() => { if (r.key === key) r.tiles.delete(k); })
    .finally(() => { r.tileLoads--; draw(); });
}

function drawLayer(i) {
  const r = renders[i];
  const inp = input();
  const v = S.view;
  const dpr = window.devicePixelRatio || 1;
  if (r.preview) ctx.drawImage(r.preview, v.ox, v.oy, inp.width * v.scale, inp.height * v.scale);
  // Full-resolution detail: the tile level whose pixels are no larger than a device pixel.
  const devScale = v.scale * dpr;
  const z = Math.max(0, Math.min(inp.levels - 1, Math.floor(-Math.log2(devScale) + 1e-9)));
  if (2 ** z >= inp.preview_factor || r.key !== r.previewKey) return;
  const span = S.info.tile * 2 ** z;
  const cw = canvas.width / dpr, ch = canvas.height / dpr;
  const x0 = Math.max(0, Math.floor(-v.ox / v.scale / span));
  const y0 = Math.max(0, Math.floor(-v.oy / v.scale / span));
  const x1 = Math.min(Math.ceil(inp.width / span), Math.ceil((cw - v.ox) / v.scale / span));
  const y1 = Math.min(Math.ceil(inp.height / span), Math.ceil((ch - v.oy) / v.scale / span));
  for (let ty = y0; ty < y1; ty++) {
    for (let tx = x0; tx < x1; tx++) {
      const k = `${z}/${tx}/${ty}`;
      const t = r.tiles.get(k);
      if (t === undefined) {
        if (r.tileLoads < 4) loadTile(i, r, z, tx, ty, k);
      } else if (t !== 'loading') {
        const w = Math.min(span, inp.width - tx * span), h = Math.min(span, inp.height - ty * span);
        ctx.drawImage(t, v.ox + tx * span * v.scale, v.oy + ty * span * v.scale, w * v.scale, h * v.scale);
      }
    }
  }
  if (r.tiles.size > 400) r.tiles.clear();
}

// "operator --flag value ..." for the flags that differ from the defaults.
function sideLabel(i) {
  const s = S.sides[i];
  const words = [s.op];
  for (const [name, flag] of S.info.flags) {
    const v = s.params[name];
    if (v !== S.info.defaults[name] && v !== '') words.push(`${flag} ${v}`);
  }
  return words.join(' ');
}

let drawQueued = false;
function draw() {
  if (drawQueued) return;
  drawQueued = true;
  requestAnimationFrame(() => {
    drawQueued = false;
    drawNow();
  });
}

function drawNow() {
  if (!S.info) return;
  const dpr = window.devicePixelRatio || 1;
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  const cw = canvas.width / dpr, ch = canvas.height / dpr;
  ctx.clearRect(0, 0, cw, ch);
  ctx.imageSmoothingEnabled = S.view.scale * dpr < 1;
  const dx = S.divider * cw;
  for (const i of S.split ? [0, 1] : [0]) {
    ctx.save();
    if (S.split) {
      ctx.beginPath();
      if (i === 0) ctx.rect(0, 0, dx, ch);
      else ctx.rect(dx, 0, cw - dx, ch);
      ctx.clip();
    }
    drawLayer(i);
    if (S.falseColour) {
      ctx.globalAlpha = S.fcOpacity;
      drawLayer(2);
      ctx.globalAlpha = 1;
    }
    ctx.restore();
  }
  if (S.split) {
    ctx.font = '12px system-ui, sans-serif';
    ctx.fillStyle = '#000a';
    const la = `A: ${sideLabel(0)}`, lb = `B: ${sideLabel(1)}`;
    ctx.fillRect(dx - ctx.measureText(la).width - 16, 8, ctx.measureText(la).width + 10, 18);
    ctx.fillRect(dx + 6, 8, ctx.measureText(lb).width + 10, 18);
    ctx.fillStyle = '#fff';
    ctx.fillText(la, dx - ctx.measureText(la).width - 11, 21);
    ctx.fillText(lb, dx + 11, 21);
  }
  const div = $('divider');
  div.hidden = !S.split;
  div.style.left = `${dx}px`;
  $('zoom').textContent = `${Math.round(S.view.scale * dpr * 100)} %`;
}

// ---- pointer: pan, zoom, divider, readout ----
let drag = null;
canvas.addEventListener('pointerdown', (e) => {
  drag = { x: e.clientX, y: e.clientY, ox: S.view.ox, oy: S.view.oy };
  canvas.setPointerCapture(e.pointerId);
  canvas.classList.add('dragging');
});
canvas.addEventListener('pointermove', (e) => {
  if (drag) {
    S.view.ox = drag.ox + e.clientX - drag.x;
    S.view.oy = drag.oy + e.clientY - drag.y;
    draw();
  }
  readout(e);
});
canvas.addEventListener('pointerup', () => { drag = null; canvas.classList.remove('dragging'); });
canvas.addEventListener('wheel', (e) => {
  e.preventDefault();
  const r = canvas.getBoundingClientRect();
  zoomAt(Math.pow(1.0015, -e.deltaY), e.clientX - r.left, e.clientY - r.top);
}, { passive: false });
canvas.addEventListener('dblclick', fit);

let divDrag = false;
const divider = $('divider');
divider.addEventListener('pointerdown', (e) => { divDrag = true; divider.setPointerCapture(e.pointerId); });
divider.addEventListener('pointermove', (e) => {
  if (!divDrag) return;
  const r = canvas.getBoundingClientRect();
  S.divider = Math.min(1, Math.max(0, (e.clientX - r.left) / r.width));
  draw();
});
divider.addEventListener('pointerup', () => { divDrag = false; });

let readoutBusy = false, readoutNext = null;
function readout(e) {
  const r = canvas.getBoundingClientRect();
  const mx = e.clientX - r.left, my = e.clientY - r.top;
  const x = Math.floor((mx - S.view.ox) / S.view.scale);
  const y = Math.floor((my - S.view.oy) / S.view.scale);
  const inp = input();
  if (x < 0 || y < 0 || x >= inp.width || y >= inp.height) return;
  const side = S.split && mx > S.divider * r.width ? 1 : 0;
  readoutNext = { x, y, side };
  if (!readoutBusy) pixelNext();
}
async function pixelNext() {
  const p = readoutNext;
  if (!p) return;
  readoutNext = null;
  readoutBusy = true;
  try {
    const d = await getJSON('/api/pixel', `${sideQuery(p.side)}&x=${p.x}&y=${p.y}`);
    const side = S.split ? `${'AB'[p.side]} ` : '';
    $('readout').textContent =
      `${side}(${d.x}, ${d.y})  world ${fmt(d.world_luminance)} cd/m²` +
      `  → display ${d.display_luminance == null ? '' : fmt(d.display_luminance, 3) + ' '}` +
      `RGB ${d.display.map((v) => v.toFixed(3)).join(' ')}  sRGB ${d.srgb8.join(' ')}`;
    $('readout').dataset.world = d.world_luminance;
  } catch (err) {
    showError(String(err.message || err));
  }
  readoutBusy = false;
  if (readoutNext) pixelNext();
}

// ---- estimate, histogram ----
let analysisBusy = false, analysisKey = null;
async function loadAnalysis() {
  const key = sideQuery(S.edit);
  if (analysisBusy || key === analysisKey) return;
  analysisBusy = true;
  try {
    S.analysis = await getJSON('/api/analysis', key);
    analysisKey = key;
    showEstimate();
    drawHistogram();
    syncParams();
  } catch (e) {
    showError(String(e.message || e));
    analysisKey = key;
  }
  analysisBusy = false;
  if (sideQuery(S.edit) !== analysisKey) loadAnalysis();
}

function showEstimate() {
  const e = S.analysis.estimate;
  const rowsE = [
    ['Lwa (stage 1 → 2)', `${fmt(e.adaptation_initial)} → ${fmt(e.adaptation)} cd/m²${e.adaptation_fixed ? ' (fixed)' : ''}`],
    ['Lwhite0', `${fmt(e.white_initial)} cd/m²${e.white_fixed ? ' (fixed)' : ''}`],
    ['Lt (dark threshold)', `${fmt(e.dark_threshold)} cd/m²`],
    ['W (Reinhard white)', fmt(e.reinhard_white)],
    ['T⁻¹(W)', `${fmt(e.white_physical)} cd/m²`],
    ['T(Lwhite0)', fmt(e.white_display_initial)],
    ['k', `${fmt(e.luminance_scale)} cd/m² per unit`],
    ['γw, γd, m', `${fmt(e.gamma_w, 3)}, ${fmt(e.gamma_d, 3)}, ${fmt(e.multiplier, 3)}`],
    ['samples (grid step)', `${e.samples} (${e.grid_step})`],
    ['used / excluded', `${e.samples_used} / ${e.samples_excluded}`],
    ['non-finite / negative', `${e.nonfinite_samples} / ${e.negative_samples}`],
  ];
  const t = $('estimate');
  t.textContent = '';
  for (const [k, v] of rowsE) {
    const tr = t.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = v;
  }
}

function drawHistogram() {
  const c = $('hist');
  const g = c.getContext('2d');
  const a = S.analysis;
  const W = c.width, H = c.height, pad = 16;
  g.clearRect(0, 0, W, H);
  const h = a.histogram;
  const max = Math.max(1, ...h.bins);
  const n = h.bins.length;
  const X = (lg) => ((lg - h.log10_min) / (h.log10_max - h.log10_min)) * W;
  g.fillStyle = '#5b6470';
  h.bins.forEach((b, i) => {
    const bh = (Math.sqrt(b / max)) * (H - pad - 4);
    g.fillRect((i / n) * W, H - pad - bh, W / n + 0.5, bh);
  });
  g.fillStyle = '#8a9099';
  g.font = '10px system-ui, sans-serif';
  for (let d = Math.ceil(h.log10_min); d <= h.log10_max; d++) {
    g.fillRect(X(d), H - pad, 1, 3);
    g.fillText(`10${d < 0 ? '⁻' : ''}${String(Math.abs(d)).split('').map((ch) => '⁰¹²³⁴⁵⁶⁷⁸⁹'[ch]).join('')}`, X(d) + 2, H - 3);
  }
  const mark = (v, colour, dash) => {
    if (!(v > 0)) return;
    g.strokeStyle = colour;
    g.setLineDash(dash ? [3, 3] : []);
    g.beginPath();
    g.moveTo(X(Math.log10(v)), 0);
    g.lineTo(X(Math.log10(v)), H - pad);
    g.stroke();
  };
  mark(a.marks.dark_threshold, '#4da3ff', true);
  mark(a.marks.adaptation, '#f0a030');
  mark(a.marks.white_initial, '#ff4d4d');
  g.setLineDash([]);
  if (a.curve.length) {
    g.strokeStyle = '#fff';
    g.lineWidth = 1.5;
    g.beginPath();
    a.curve.forEach((y, i) => {
      const px = (i / (a.curve.length - 1)) * W, py = (H - pad) - y * (H - pad - 4);
      if (i) g.lineTo(px, py); else g.moveTo(px, py);
    });
    g.stroke();
    g.lineWidth = 1;
  }
}

function drawLegend() {
  const c = $('legend');
  const g = c.getContext('2d');
  const stops = S.info.false_colour;
  const lo = stops[0][0], hi = stops[stops.length - 1][0];
  const grad = g.createLinearGradient(0, 0, c.width, 0);
  for (const [x, [r, gg, b]] of stops) grad.addColorStop((x - lo) / (hi - lo), `rgb(${r},${gg},${b})`);
  g.fillStyle = grad;
  g.fillRect(0, 0, c.width, 16);
  g.fillStyle = '#aab';
  g.font = '10px system-ui, sans-serif';
  for (const [x] of stops) {
    const px = ((x - lo) / (hi - lo)) * (c.width - 24);
    g.fillText(`1e${x}`, px, 29);
  }
}

// ---- sequence ----
let seqBusy = false, seqKey = null;
async function loadSequence() {
  if (!S.info.sequence) return;
  const key = sideQuery(0).replace(/(^|&)img=\d+/, '');
  if (seqBusy || key === seqKey) { drawSequence(); return; }
  seqBusy = true;
  try {
    S.sequence = await getJSON('/api/sequence', sideQuery(0));
    seqKey = key;
  } catch (e) {
    showError(String(e.message || e));
    seqKey = key;
  }
  seqBusy = false;
  drawSequence();
  loadSequence();
}

function drawSequence() {
  const q = S.sequence;
  if (!q) return;
  const c = $('seqChart');
  const g = c.getContext('2d');
  const W = c.width, H = c.height;
  g.clearRect(0, 0, W, H);
  const series = [q.raw.adaptation, q.filtered.adaptation, q.raw.white_physical, q.filtered.white_physical];
  const vals = series.flat().filter((v) => v > 0).map(Math.log10);
  const lo = Math.floor(Math.min(...vals)), hi = Math.ceil(Math.max(...vals, lo + 1));
  const n = q.raw.adaptation.length;
  const X = (i) => (n > 1 ? (i / (n - 1)) * (W - 8) + 4 : W / 2);
  const Y = (v) => H - 4 - ((Math.log10(v) - lo) / (hi - lo)) * (H - 8);
  const line = (s, colour, width) => {
    g.strokeStyle = colour;
    g.lineWidth = width;
    g.beginPath();
    let started = false;
    s.forEach((v, i) => {
      if (!(v > 0)) { started = false; return; }
      if (started) g.lineTo(X(i), Y(v)); else g.moveTo(X(i), Y(v));
      started = true;
    });
    g.stroke();
  };
  line(q.raw.adaptation, '#7c8591', 1);
  line(q.raw.white_physical, '#7c8591', 1);
  line(q.filtered.adaptation, '#f0a030', 2);
  line(q.filtered.white_physical, '#f0a030', 2);
  g.lineWidth = 1;
  g.strokeStyle = '#fff';
  g.beginPath();
  g.moveTo(X(S.img), 0);
  g.lineTo(X(S.img), H);
  g.stroke();
  g.fillStyle = '#8a9099';
  g.font = '10px system-ui, sans-serif';
  g.fillText(`10^${hi}`, 4, 12);
  g.fillText(`10^${lo}`, 4, H - 6);
}

// ---- export, command ----
function stem() {
  return input().name.replace(/\.[^.]*$/, '');
}

async function doExport() {
  const path = $('exportName').value.trim();
  $('exportStatus').textContent = 'exporting…';
  try {
    const r = await fetch(url('/api/export'), {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({
        query: sideQuery(S.edit),
        path,
        overwrite: $('overwrite').checked,
        space: $('exportSpace').value,
        gain_map: $('exportGainMap').checked,
      }),
    });
    const body = await r.text();
    if (!r.ok) throw new Error(body);
    const d = JSON.parse(body);
    $('exportStatus').textContent = `wrote ${d.path} in ${d.seconds.toFixed(2)} s`;
    $('exportStatus').dataset.written = d.path;
    $('command').textContent = d.command;
  } catch (e) {
    $('exportStatus').textContent = `not written: ${e.message || e}`;
  }
}

// ---- HDR preview ----
// A gain-map JPEG of the preview in an <img>: browsers apply gain maps to images, not to a
// 2D canvas, so the HDR rendition is shown beside the canvas rather than in it.
async function showHdr() {
  const h = $('hdrHeadroom').value;
  const q = sideQuery(S.edit) + (h ? `&headroom=${h}` : '');
  const info = $('hdrInfo');
  info.textContent = 'rendering…';
  $('hdrOverlay').hidden = false;
  try {
    const r = await fetch(url('/api/gainmap', q));
    if (!r.ok) throw new Error(await r.text());
    const blob = await r.blob();
    const img = $('hdrImg');
    if (img.src.startsWith('blob:')) URL.revokeObjectURL(img.src);
    img.src = URL.createObjectURL(blob);
    await img.decode();
    const n = (k) => Number(r.headers.get(k)).toFixed(2);
    const hdr = window.matchMedia('(dynamic-range: high)').matches;
    info.textContent = `headroom ${n('X-Headroom')} stops, log2 boost ${n('X-Gain-Min')} to ${n('X-Gain-Max')} `
      + `(${img.naturalWidth}×${img.naturalHeight}, ${blob.size} bytes); `
      + (hdr ? 'this display reports HDR' : 'this display reports no HDR: its SDR picture is shown');
  } catch (e) {
    info.textContent = `no HDR preview: ${e.message || e}`;
  }
}

async function updateCommand() {
  try {
    const out = encodeURIComponent($('exportName').value.trim());
    const r = await fetch(url('/api/command', `${sideQuery(S.edit)}&out=${out}`));
    $('command').textContent = await r.text();
  } catch (e) {
    showError(String(e.message || e));
  }
}

async function copyCommand() {
  await updateCommand();
  const text = $('command').textContent;
  try {
    await navigator.clipboard.writeText(text);
    $('exportStatus').textContent = 'command copied';
  } catch (_) {
    const range = document.createRange();
    range.selectNodeContents($('command'));
    getSelection().removeAllRanges();
    getSelection().addRange(range);
    $('exportStatus').textContent = document.execCommand('copy') ? 'command copied' : 'select and copy the command below';
  }
}

// ---- inputs ----
function buildStrip() {
  const strip = $('strip');
  strip.textContent = '';
  if (S.info.inputs.length < 2 || S.info.sequence) return;
  S.info.inputs.forEach((inp, i) => {
    const im = document.createElement('img');
    im.src = url('/api/thumb', `img=${i}`);
    im.alt = im.title = inp.name;
    im.dataset.img = i;
    im.addEventListener('click', () => selectImage(i));
    strip.appendChild(im);
  });
}

function selectImage(i) {
  const refit = S.img !== i && (input().width !== S.info.inputs[i].width || input().height !== S.info.inputs[i].height);
  S.img = i;
  for (const im of $('strip').children) im.classList.toggle('current', Number(im.dataset.img) === i);
  $('frame').value = i;
  $('frameNo').textContent = `${i + 1} / ${S.info.inputs.length}`;
  $('exportName').value = `${stem()}-view.png`;
  const inp = input();
  $('title').textContent = `${inp.name} — ${inp.width}×${inp.height}`;
  if (refit) fit();
  changed();
}

// ---- wiring ----
let changeQueued = false;
function changed() {
  syncOperators();
  if (changeQueued) return;
  changeQueued = true;
  // A task, not an animation frame: requests go out even while the tab is in the background.
  setTimeout(() => {
    changeQueued = false;
    refresh();
    loadAnalysis();
    loadSequence();
    updateCommand();
  }, 0);
}

function wire() {
  $('split').addEventListener('change', () => {
    S.split = $('split').checked;
    document.body.classList.toggle('split', S.split);
    if (!S.split) { S.edit = 0; $('editA').checked = true; syncParams(); }
    changed();
  });
  for (const id of ['editA', 'editB']) {
    $(id).addEventListener('change', () => {
      S.edit = $('editB').checked ? 1 : 0;
      analysisKey = null;
      syncParams();
      changed();
    });
  }
  $('copyAB').addEventListener('click', () => {
    S.sides[1] = { op: S.sides[0].op, params: { ...S.sides[0].params } };
    syncParams();
    changed();
  });
  $('resetAll').addEventListener('click', () => {
    S.sides[S.edit].params = { ...S.info.defaults };
    syncParams();
    changed();
  });
  $('falseColour').addEventListener('change', () => { S.falseColour = $('falseColour').checked; changed(); });
  $('fcOpacity').addEventListener('input', () => { S.fcOpacity = $('fcOpacity').value / 100; draw(); });
  $('fit').addEventListener('click', fit);
  $('one').addEventListener('click', () => oneToOne());
  $('export').addEventListener('click', doExport);
  $('hdrPreview').addEventListener('click', showHdr);
  $('hdrClose').addEventListener('click', () => { $('hdrOverlay').hidden = true; });
  $('copyCmd').addEventListener('click', copyCommand);
  $('exportName').addEventListener('change', updateCommand);
  // A gain map is a JPEG; the HDR spaces write 16-bit PNG: the name follows.
  const ext = (e) => {
    $('exportName').value = $('exportName').value.replace(/(\.[^./]*)?$/, e);
  };
  $('exportGainMap').addEventListener('change', () => {
    if ($('exportGainMap').checked) {
      $('exportSpace').value = 'srgb';
      ext('.jpg');
    }
  });
  $('exportSpace').addEventListener('change', () => {
    if ($('exportSpace').value.startsWith('rec2100')) {
      $('exportGainMap').checked = false;
      ext('.png');
    }
  });
  $('frame').addEventListener('input', () => selectImage(Number($('frame').value)));
  for (const id of ['fps', 'tau', 'filter']) {
    $(id).addEventListener('change', () => {
      const v = $(id).value;
      if (id === 'filter') S.temporal.filter = v;
      else if (Number(v) > 0 || (id === 'tau' && Number(v) === 0)) S.temporal[id] = Number(v);
      changed();
    });
  }
  window.addEventListener('resize', resize);
  window.addEventListener('keydown', (e) => {
    if (e.target.tagName === 'INPUT' || e.target.tagName === 'SELECT') return;
    if (e.key === 'f') fit();
    else if (e.key === '1') oneToOne();
    else if (e.key === '+' || e.key === '=') zoomAt(1.25);
    else if (e.key === '-') zoomAt(0.8);
  });
}

async function main() {
  $('canvasSpace').textContent = CANVAS_SPACE === 'display-p3' ? 'canvas Display P3' : 'canvas sRGB';
  try {
    S.info = await getJSON('/api/info');
  } catch (e) {
    showError(String(e.message || e));
    return;
  }
  const init = S.info.initial;
  S.sides[0] = { op: init.op, params: { ...init.params } };
  S.sides[1] = { op: init.op, params: { ...init.params } };
  S.temporal = { ...S.info.temporal };
  buildOperators();
  buildParams();
  buildStrip();
  drawLegend();
  wire();
  if (S.info.sequence) {
    $('seqPanel').hidden = false;
    $('frame').max = S.info.inputs.length - 1;
    $('fps').value = S.temporal.fps;
    $('tau').value = S.temporal.tau;
    $('filter').value = S.temporal.filter;
  }
  resize();
  fit();
  selectImage(0);
  syncParams();
  stats.ready = true;
}

main();

/* Parcel3D browse: the grid (virtualised, filtered) and the scene page (overlays, record, keys).
 *
 * Data comes from script files (file:// cannot fetch in Chromium): data/index.js sets P3D_INDEX,
 * data/rows-NNN.js call P3D_ROWS(k, rows), scene/<id>/record.js calls P3D_SCENE(view) when the scene
 * page asks for it. Nothing is loaded from the network. Test hooks: body[data-view], body[data-ready],
 * body[data-scene], #count[data-count], window.P3D_DRAWN (the coordinates the scene page drew, in
 * image pixels, read back from the SVG) and window.P3D_READY_MS (when the grid became interactive).
 */
"use strict";

(function () {
  const IDX = window.P3D_INDEX;
  const chunks = [];
  const records = new Map();     // scene id -> record view
  const waiting = new Map();     // scene id -> [callbacks]
  const SVG = "http://www.w3.org/2000/svg";
  const state = {
    rows: [], byId: new Map(), filtered: [], view: null, scene: null, gridScroll: 0,
    toggles: {box3d: true, tight: true, proj: false, mask: false, depth: false, heat: false, opacity: 0.75},
  };
  const $ = (id) => document.getElementById(id);

  window.P3D_ROWS = function (k, part) { chunks[k] = part; };
  window.P3D_SCENE = function (view) {
    records.set(view.id, view);
    const cbs = waiting.get(view.id) || [];
    waiting.delete(view.id);
    cbs.forEach((cb) => cb(view, null));
  };

  function url(rel) {
    return String(rel).split("/").map((s) => (s === ".." || s === "." ? s : encodeURIComponent(s))).join("/");
  }
  function releaseUrl(rel) { return url(IDX.root + rel); }
  function fmt(v, digits) { return typeof v === "number" ? +v.toFixed(digits === undefined ? 3 : digits) : v; }
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function fatal(text) {
    const p = $("fatal");
    p.textContent = text;
    p.hidden = false;
    document.body.dataset.view = "error";
  }

  /* ---------------------------------------------------------------- rows and filters */

  function decodeRows() {
    const f = IDX.fields, d = IDX.dicts;
    const col = Object.fromEntries(f.map((name, i) => [name, i]));
    let i = 0;
    for (const part of chunks) {
      for (const r of part || []) {
        const row = {
          i: i++, id: r[col.id], split: d.split[r[col.split]], damaged: r[col.damaged],
          face: d.face[r[col.face]], preset: d.preset[r[col.preset]], vis: r[col.vis],
          env: d.env[r[col.env]], rest: d.rest[r[col.rest]], missing: r[col.missing], th: r[col.th],
          model: d.model[r[col.model]],
        };
        row.text = (row.id + " " + row.model).toLowerCase();
        state.rows.push(row);
        state.byId.set(row.id, row);
      }
    }
  }

  function fillSelect(id, field, labelOf) {
    const select = $(id);
    const counts = new Map();
    for (const r of state.rows) counts.set(r[field], (counts.get(r[field]) || 0) + 1);
    const values = IDX.dicts[field].filter((v) => counts.has(v) && v !== "");
    for (const v of values) {
      const o = el("option", null, (labelOf ? labelOf(v) : v) + " (" + counts.get(v) + ")");
      o.value = v;
      select.appendChild(o);
    }
    if (!values.length) select.disabled = true;
  }

  function readFilters() {
    const num = (id, dflt) => { const v = parseFloat($(id).value); return Number.isFinite(v) ? v : dflt; };
    return {
      split: $("f-split").value, cat: $("f-cat").value, face: $("f-face").value, preset: $("f-preset").value,
      vmin: num("f-vmin", 0), vmax: num("f-vmax", 1), occ: $("f-occ").checked, env: $("f-env").value,
      rest: $("f-rest").value, text: $("f-text").value.trim().toLowerCase(),
    };
  }

  function matches(r, f) {
    if (f.split && r.split !== f.split) return false;
    if (f.cat !== "" && String(r.damaged) !== f.cat) return false;
    if (f.face && r.face !== f.face) return false;
    if (f.preset && r.preset !== f.preset) return false;
    if (r.vis < f.vmin || r.vis > f.vmax) return false;
    if (f.occ && !(r.vis < 1)) return false;
    if (f.env && r.env !== f.env) return false;
    if (f.rest && r.rest !== f.rest) return false;
    if (f.text && r.text.indexOf(f.text) < 0) return false;
    return true;
  }

  function applyFilters() {
    const f = readFilters();
    state.filtered = state.rows.filter((r) => matches(r, f));
    const count = $("count");
    count.textContent = state.filtered.length + " of " + state.rows.length + " scenes";
    count.dataset.count = String(state.filtered.length);
    $("grid-empty").hidden = state.filtered.length > 0;
    // new matches start at the top of the grid (not wherever the old, longer list was scrolled to)
    if (state.view === "grid" && window.scrollY > 0) window.scrollTo(0, 0);
    layoutGrid(true);
  }

  /* ---------------------------------------------------------------- the grid (virtualised) */

  const grid = {cellW: 0, cellH: 0, cols: 1, tiles: new Map()};
  const CAPTION_H = 56;  // below each thumbnail: scene id, then category and visibility

  function layoutGrid(reset) {
    const box = $("grid");
    const thumbH = Math.max(40, ...state.rows.map((r) => r.th || 0).slice(0, 2000));
    grid.cellW = IDX.thumb_width + 12;
    grid.cellH = thumbH + CAPTION_H;
    grid.cols = Math.max(1, Math.floor(box.clientWidth / grid.cellW));
    const rows = Math.ceil(state.filtered.length / grid.cols);
    box.style.height = rows * grid.cellH + "px";
    if (reset) {
      for (const t of grid.tiles.values()) t.remove();
      grid.tiles.clear();
    }
    drawGrid();
  }

  function tile(r) {
    const a = el("a", "tile" + (r.missing ? " missing" : ""));
    a.href = "#scene=" + encodeURIComponent(r.id);
    a.dataset.scene = r.id;
    a.title = r.id + " — " + r.model;
    const frame = el("div", "thumb");
    frame.style.height = (grid.cellH - CAPTION_H) + "px";
    if (r.missing) {
      frame.appendChild(el("span", "missing-text", "image missing"));
    } else {
      const img = el("img");
      img.src = url(IDX.thumbs + "/" + r.id + ".jpg");
      img.alt = r.id;
      img.width = IDX.thumb_width;
      img.height = r.th;
      img.decoding = "async";
      frame.appendChild(img);
    }
    a.appendChild(frame);
    a.appendChild(el("div", "sid", r.id));
    const cap = el("div", "cap");
    const badge = el("span", "badge " + (r.damaged ? "dmg" : "ok"), r.damaged ? "damaged" + (r.face ? " " + r.face : "") : "intact");
    cap.appendChild(badge);
    // rounded down, so a partly hidden target never reads "1"
    cap.appendChild(el("span", "vis" + (r.vis < 1 ? " occ" : ""), "vis " + (r.vis < 0 ? "?" : Math.floor(r.vis * 100) / 100)));
    a.appendChild(cap);
    return a;
  }

  function drawGrid() {
    if (state.view !== "grid") return;
    const box = $("grid"), layer = $("grid-layer");
    const top = box.getBoundingClientRect().top;
    const first = Math.max(0, Math.floor(-top / grid.cellH) - 2);
    const last = Math.min(Math.ceil(state.filtered.length / grid.cols),
                          Math.ceil((window.innerHeight - top) / grid.cellH) + 2);
    const want = new Set();
    for (let row = first; row < last; row++) {
      for (let c = 0; c < grid.cols; c++) {
        const k = row * grid.cols + c;
        if (k >= state.filtered.length) break;
        const r = state.filtered[k];
        want.add(r.id);
        let t = grid.tiles.get(r.id);
        if (!t) {
          t = tile(r);
          grid.tiles.set(r.id, t);
          layer.appendChild(t);
        }
        t.style.transform = "translate(" + c * grid.cellW + "px," + row * grid.cellH + "px)";
      }
    }
    for (const [id, t] of grid.tiles) {
      if (!want.has(id)) { t.remove(); grid.tiles.delete(id); }
    }
  }

  /* ---------------------------------------------------------------- the scene page */

  function loadRecord(id, cb) {
    if (records.has(id)) { cb(records.get(id), null); return; }
    if (waiting.has(id)) { waiting.get(id).push(cb); return; }
    waiting.set(id, [cb]);
    const s = document.createElement("script");
    s.src = url(IDX.scene_dir + "/" + id + "/" + IDX.record);
    s.onerror = function () {
      const cbs = waiting.get(id) || [];
      waiting.delete(id);
      cbs.forEach((f) => f(null, "cannot load " + s.src));
      s.remove();
    };
    s.onload = function () { s.remove(); };
    document.head.appendChild(s);
  }

  function neighbours(id) {
    let list = state.filtered;
    let pos = list.findIndex((r) => r.id === id);
    let scope = "filtered";
    if (pos < 0) { list = state.rows; pos = list.findIndex((r) => r.id === id); scope = "all"; }
    return {prev: pos > 0 ? list[pos - 1].id : null, next: pos >= 0 && pos < list.length - 1 ? list[pos + 1].id : null,
            pos: pos, total: list.length, scope: scope};
  }

  function svgEl(tag, attrs, parent) {
    const e = document.createElementNS(SVG, tag);
    for (const k in attrs) e.setAttribute(k, String(attrs[k]));
    if (parent) parent.appendChild(e);
    return e;
  }

  function drawOverlays(view) {
    const W = view.image.width, H = view.image.height, d = view.draw;
    const svg = $("ov-svg");
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    svg.setAttribute("viewBox", "0 0 " + W + " " + H);
    const drawn = {scene: view.id, corners: null, edges: [], proj: null, tight: null};
    const g3 = svgEl("g", {id: "g-box3d", "class": "box3d"}, svg);
    if (d.corners) {
      const front = new Set(d.front.map((e) => e[0] + "-" + e[1]));
      for (const [a, b] of d.edges) {
        const isFront = front.has(a + "-" + b);
        const p = d.corners[a], q = d.corners[b];
        svgEl("line", {x1: p[0], y1: p[1], x2: q[0], y2: q[1], "class": isFront ? "edge front" : "edge",
                       "data-a": a, "data-b": b}, g3);
      }
      // "+x" just outside the +x end: from the box's centre through the centre of that face, a bit further
      const mean = (ks) => [0, 1].map((j) => ks.reduce((s, k) => s + d.corners[k][j], 0) / ks.length);
      const fc = mean([1, 2, 5, 6]), bc = mean([0, 1, 2, 3, 4, 5, 6, 7]);
      const dx = fc[0] - bc[0], dy = fc[1] - bc[1], len = Math.hypot(dx, dy) || 1;
      const k = W / Math.max(1, svg.clientWidth);  // image pixels per screen pixel
      const push = Math.max(0.3 * len, 16 * k), margin = 10 * k;
      const cx = Math.min(W - margin, Math.max(margin, fc[0] + dx / len * push));
      const cy = Math.min(H - margin, Math.max(margin, fc[1] + dy / len * push));
      const label = svgEl("text", {x: cx.toFixed(2), y: cy.toFixed(2), "class": "xlabel"}, g3);
      label.textContent = "+x";
      scaleLabels();
    }
    const rect = (id, b, cls) => {
      if (!b) return null;
      return svgEl("rect", {id: id, x: b[0], y: b[1], width: b[2] - b[0], height: b[3] - b[1], "class": cls}, svg);
    };
    rect("r-tight", d.tight, "tight");
    rect("r-proj", d.proj, "proj");
    // read back what was drawn (the test compares it with the record)
    const lines = g3.querySelectorAll("line");
    if (lines.length) {
      const corners = [];
      lines.forEach((ln) => {
        const a = +ln.dataset.a, b = +ln.dataset.b;
        const p = [+ln.getAttribute("x1"), +ln.getAttribute("y1")], q = [+ln.getAttribute("x2"), +ln.getAttribute("y2")];
        corners[a] = p; corners[b] = q;
        drawn.edges.push({a: a, b: b, front: ln.classList.contains("front")});
      });
      drawn.corners = corners;
    }
    const back = (id) => {
      const r = document.getElementById(id);
      if (!r) return null;
      const x = +r.getAttribute("x"), y = +r.getAttribute("y");
      return [x, y, x + +r.getAttribute("width"), y + +r.getAttribute("height")];
    };
    drawn.tight = back("r-tight");
    drawn.proj = back("r-proj");
    window.P3D_DRAWN = drawn;
    applyToggles(view);
  }

  /* SVG text is in image pixels: keep the "+x" label about 15 screen pixels high at any zoom. */
  function scaleLabels() {
    const svg = $("ov-svg");
    const vb = svg.viewBox.baseVal;
    const k = vb && vb.width && svg.clientWidth ? vb.width / svg.clientWidth : 1;
    svg.querySelectorAll("text").forEach((t) => {
      t.setAttribute("font-size", (15 * k).toFixed(3));
      t.setAttribute("stroke-width", (3 * k).toFixed(3));
    });
  }

  function applyToggles(view) {
    const t = state.toggles;
    const show = (node, on) => { if (node) node.setAttribute("display", on ? "inline" : "none"); };
    show(document.getElementById("g-box3d"), t.box3d);
    show(document.getElementById("r-tight"), t.tight);
    show(document.getElementById("r-proj"), t.proj);
    for (const kind of ["mask", "depth", "heat"]) {
      const img = $("ov-" + kind);
      const has = !!(view && view.files[kind]);
      $("t-" + kind).disabled = !has;
      img.hidden = !(has && t[kind]);
      img.style.opacity = String(t.opacity);
    }
  }

  function legendBar(colours) {
    const bar = el("div", "bar");
    bar.style.background = "linear-gradient(to right, " + colours.join(", ") + ")";
    return bar;
  }

  function drawLegends(view) {
    const box = $("legends");
    box.textContent = "";
    const L = IDX.legend;
    const sec = (title) => { const s = el("section", "legend"); s.appendChild(el("h3", null, title)); box.appendChild(s); return s; };
    let s = sec("3D box and 2D boxes");
    s.appendChild(el("p", null, view.draw.corners
      ? "The annotation's 3D box (bbox3D_cam) projected with K; its +x end (x = +L/2, corners 1, 2, 5, 6) in red. "
        + "White: bbox2D_tight (the visible pixels). Dashed yellow: bbox2D_proj (around the 8 projected corners)."
      : "The box is behind the camera: nothing is projected."));
    if (view.files.mask) {
      s = sec("instance mask");
      const p = el("p");
      const present = new Set(view.mask_ids || []);
      const sw = (c, text, id) => {
        const k = el("span", "sw");
        k.style.background = c;
        p.appendChild(k);
        p.appendChild(document.createTextNode(" " + text + " (id " + id + (present.has(id) ? "" : ", no pixel") + ")  "));
      };
      const instances = view.image.mask_instances || [];
      sw(L.mask_target, "target", (instances.find((m) => m.kind === "target") || {instance_id: 1}).instance_id);
      instances.filter((m) => m.kind !== "target").forEach((m) => {
        sw(L.mask_distractors[(m.instance_id - 2) % L.mask_distractors.length], m.model, m.instance_id);
      });
      s.appendChild(p);
    }
    if (view.files.depth && view.depth_range) {
      s = sec("depth");
      s.appendChild(legendBar(L.depth));
      s.appendChild(el("p", "ends", fmt(view.depth_range[0], 3) + " m (near) … " + fmt(view.depth_range[1], 3) + " m (far)"));
      s.appendChild(el("p", null, "z-depth along the optical axis from depth.exr; no colour where no surface was hit."));
    }
    if (view.annotation && view.annotation.category_id === 1) {
      s = sec("damage heat map");
      if (view.heat) {
        s.appendChild(legendBar(L.heat));
        s.appendChild(el("p", "ends", "0 mm … " + fmt(view.heat.scale_m * 1000, 1) + " mm or more"));
        const p = el("p", null, "On each visible target pixel: how far its surface point (back-projected from depth.exr) lies "
          + "from the surface of the intact cuboid, the annotation's 3D box (the undamaged parcel): dented in or bulging out. "
          + "Dark: on the box face; bright: deformed. " + view.heat.outside + " of " + view.heat.pixels
          + " points bulge out of the box.");
        s.appendChild(p);
        s.appendChild(el("p", null, "mean " + fmt(view.heat.mean_m * 1000, 1) + " mm, max " + fmt(view.heat.max_m * 1000, 1)
          + " mm over " + view.heat.pixels + " pixels."));
      } else {
        s.appendChild(el("p", null, "not available (no visible target pixel, no depth or mask, or the box is behind the camera)."));
      }
    }
  }

  function flatten(prefix, value, out) {
    if (value && typeof value === "object" && !Array.isArray(value)) {
      const keys = Object.keys(value).sort();
      if (!keys.length) out.push([prefix, "{}"]);
      for (const k of keys) flatten(prefix ? prefix + "." + k : k, value[k], out);
    } else {
      out.push([prefix, typeof value === "string" ? value : JSON.stringify(value)]);
    }
  }

  function drawFields(view) {
    const body = $("fields").tBodies[0];
    body.textContent = "";
    const section = (title, obj) => {
      const tr = el("tr", "sec");
      const th = el("th", null, title);
      th.colSpan = 2;
      tr.appendChild(th);
      body.appendChild(tr);
      const rows = [];
      flatten("", obj, rows);
      for (const [k, v] of rows) {
        const r = el("tr");
        r.appendChild(el("td", "k", k));
        r.appendChild(el("td", "v", v));
        body.appendChild(r);
      }
    };
    if (view.annotation && Object.keys(view.annotation).length) section("annotation (Parcel3D_" + view.split + ".json)", view.annotation);
    section("image", view.image);
    if (view.spec && Object.keys(view.spec).length) section("spec (the scene's annotations.json)", view.spec);
  }

  function showScene(id) {
    const row = state.byId.get(id);
    setView("scene");
    state.scene = id;
    document.body.dataset.scene = id;
    delete document.body.dataset.ready;
    $("scene-title").textContent = id;
    const nb = neighbours(id);
    $("prev").disabled = !nb.prev;
    $("next").disabled = !nb.next;
    $("scene-pos").textContent = row ? (nb.pos + 1) + " / " + nb.total + (nb.scope === "filtered" ? " (filtered)" : "") : "not in the index";
    if (!row) { fatal("no scene " + id + " in this release"); return; }
    loadRecord(id, (view, err) => {
      if (state.scene !== id) return;
      if (err) { fatal(err); return; }
      renderScene(view);
      if (nb.next) loadRecord(nb.next, () => {});
      if (nb.prev) loadRecord(nb.prev, () => {});
    });
  }

  function renderScene(view) {
    const W = view.image.width, H = view.image.height;
    const stage = $("stage");
    stage.style.aspectRatio = W + " / " + H;
    stage.style.width = "min(100%, calc((100vh - 9rem) * " + (W / H).toFixed(6) + "))";
    const img = $("scene-img"), miss = $("scene-missing");
    if (view.files.rgb) {
      img.hidden = false;
      miss.hidden = true;
      img.src = releaseUrl(view.files.rgb);
      img.alt = view.id;
    } else {
      img.hidden = true;
      img.removeAttribute("src");
      miss.hidden = false;
      miss.textContent = "missing: " + (view.missing.rgb || "rgb image");
    }
    for (const kind of ["mask", "depth", "heat"]) {
      const ov = $("ov-" + kind);
      if (view.files[kind]) ov.src = url(view.files[kind]); else ov.removeAttribute("src");
    }
    drawOverlays(view);
    drawLegends(view);
    drawFields(view);
    const done = () => { if (state.scene === view.id) document.body.dataset.ready = "scene"; };
    if (view.files.rgb && !img.complete) { img.onload = done; img.onerror = done; } else done();
  }

  /* ---------------------------------------------------------------- views, routing, keys */

  function setView(v) {
    if (state.view === "grid" && v !== "grid") state.gridScroll = window.scrollY;
    state.view = v;
    document.body.dataset.view = v;
    $("grid-view").hidden = v !== "grid";
    $("scene-view").hidden = v !== "scene";
    $("fatal").hidden = true;
  }

  function showGrid() {
    const was = state.view;
    setView("grid");
    state.scene = null;
    delete document.body.dataset.scene;
    layoutGrid(false);
    if (was === "scene") window.scrollTo(0, state.gridScroll);
    drawGrid();
    document.body.dataset.ready = "grid";
  }

  function route() {
    const m = /^#scene=(.+)$/.exec(location.hash);
    if (m) showScene(decodeURIComponent(m[1])); else showGrid();
  }

  function go(id) {
    if (!id) return;
    history.replaceState(null, "", "#scene=" + encodeURIComponent(id));
    showScene(id);
  }

  function toGrid() {
    if (location.hash) history.pushState(null, "", location.pathname + location.search);
    showGrid();
  }

  function onKey(e) {
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    const t = e.target;
    const typing = t && (t.tagName === "SELECT" || t.tagName === "TEXTAREA"
      || (t.tagName === "INPUT" && !["checkbox", "radio", "button"].includes(t.type)));
    if (e.key === "Escape") {
      if (state.view === "scene") { e.preventDefault(); toGrid(); } else if (typing) t.blur();
      return;
    }
    if (state.view !== "scene" || typing) return;
    if (e.key === "ArrowRight") { e.preventDefault(); go(neighbours(state.scene).next); }
    if (e.key === "ArrowLeft") { e.preventDefault(); go(neighbours(state.scene).prev); }
  }

  function init() {
    if (!IDX || IDX.format !== 1) { fatal("data/index.js is missing or of another version: run 'python -m farm browse' again"); return; }
    decodeRows();
    $("release-name").textContent = IDX.release;
    document.title = "Parcel3D browse — " + IDX.release;
    if (state.rows.length !== IDX.count) {
      fatal("only " + state.rows.length + " of " + IDX.count + " scenes loaded (a data/rows-*.js file is missing)");
    }
    fillSelect("f-split", "split");
    fillSelect("f-face", "face");
    fillSelect("f-preset", "preset");
    fillSelect("f-env", "env");
    fillSelect("f-rest", "rest");
    const form = $("filters");
    form.addEventListener("input", applyFilters);
    form.addEventListener("change", applyFilters);
    form.addEventListener("submit", (e) => e.preventDefault());
    $("f-reset").addEventListener("click", () => { form.reset(); applyFilters(); });
    for (const k of ["box3d", "tight", "proj", "mask", "depth", "heat"]) {
      const box = $("t-" + k);
      box.checked = state.toggles[k];
      box.addEventListener("change", () => { state.toggles[k] = box.checked; applyToggles(records.get(state.scene)); });
    }
    $("t-opacity").addEventListener("input", (e) => { state.toggles.opacity = +e.target.value; applyToggles(records.get(state.scene)); });
    $("prev").addEventListener("click", () => go(neighbours(state.scene).prev));
    $("next").addEventListener("click", () => go(neighbours(state.scene).next));
    $("back").addEventListener("click", (e) => { e.preventDefault(); toGrid(); });
    $("home").addEventListener("click", (e) => { e.preventDefault(); toGrid(); });
    document.addEventListener("keydown", onKey);
    window.addEventListener("hashchange", route);
    window.addEventListener("popstate", route);
    let pending = false;
    const redraw = () => { if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; drawGrid(); }); } };
    window.addEventListener("scroll", redraw, {passive: true});
    window.addEventListener("resize", () => { if (state.view === "grid") layoutGrid(false); else scaleLabels(); });
    state.view = "grid";
    $("grid-view").hidden = false;
    applyFilters();
    route();
    window.P3D_READY_MS = performance.now();
  }

  document.addEventListener("DOMContentLoaded", init);
})();

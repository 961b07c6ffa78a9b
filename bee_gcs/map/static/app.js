// bee-gcs operator map: draws what the ground station sends, sends what the operator asks.
// No framework and no network but the ground station itself: it must work under a canopy.
"use strict";

(function () {
  const ROLE_COLOURS = [
    ["plan", "#1f6fd1"],
    ["takeoff", "#4aa3df"],
    ["returning", "#8e44ad"],
    ["home", "#2e8b57"],
    ["down", "#6b6b6b"],
    ["ground", "#9a9a9a"],
    ["lost", "#d4145a"],
    ["pilot", "#e67e22"],
    ["autopilot failsafe", "#c0392b"],
    ["quarantined", "#111111"],
  ];
  const TRAIL_POINTS = 60;
  const state = {
    mission: null,
    role: "viewer",
    replay: false,
    vehicles: new Map(), // key -> {view, marker, trail, setpoint, line, row, points}
    hotspots: [],
    frames: 0,
    frameTimesMs: [],
    acks: [],
    lastFrame: null,
    commandSeq: 0,
    ws: null,
    ended: false,
  };
  window.beeMap = state;

  const map = L.map("map", { preferCanvas: true, zoomSnap: 0.25, attributionControl: true });
  state.map = map;
  const canvas = L.canvas({ padding: 0.3 });
  const layers = {
    grid: L.layerGroup().addTo(map),
    estimates: L.layerGroup().addTo(map),
    hotspots: L.layerGroup().addTo(map),
    drops: L.layerGroup().addTo(map),
    detections: L.layerGroup().addTo(map),
    trails: L.layerGroup().addTo(map),
    setpoints: L.layerGroup().addTo(map),
    vehicles: L.layerGroup().addTo(map),
    ids: L.layerGroup().addTo(map),
  };
  state.layers = layers; // what the map draws: tests read it back
  let heatOverlay = null;
  let posteriorOverlay = null;
  const overlaysControl = L.control.layers(null, {
    "grid & area": layers.grid,
    "estimates": layers.estimates,
    "hotspots & sensors": layers.hotspots,
    "drops": layers.drops,
    "detections": layers.detections,
    "trails": layers.trails,
    "setpoints": layers.setpoints,
    "vehicle ids": layers.ids,
  }, { collapsed: true }).addTo(map);

  function colourOf(role) {
    for (const [prefix, colour] of ROLE_COLOURS) {
      if (role === prefix || role.startsWith(prefix)) return colour;
    }
    return "#444";
  }

  function el(id) { return document.getElementById(id); }

  function fmtClock(t) {
    if (t === null || t === undefined || !isFinite(t)) return "-";
    const s = Math.max(0, Math.floor(t));
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
    const mm = h ? String(m).padStart(2, "0") : String(m);
    return (h ? h + ":" : "") + mm + ":" + String(sec).padStart(2, "0");
  }

  function fmt(v, digits) { return v === null || v === undefined ? "-" : Number(v).toFixed(digits); }

  // -- the mission: drawn once ----------------------------------------------------------------

  function drawMission(doc) {
    state.mission = doc;
    el("mission-name").textContent = doc.name;
    document.title = "bee-gcs · " + doc.name;
    if (doc.tiles) {
      L.tileLayer(doc.tiles.url, {
        minZoom: doc.tiles.min_zoom, maxZoom: doc.tiles.max_zoom,
        maxNativeZoom: doc.tiles.max_zoom, attribution: doc.tiles.attribution || "",
      }).addTo(map);
    }
    // Not interactive: on a canvas a polygon takes every click inside it, and the map's own
    // click (adding a hotspot) would never fire.
    L.polygon(doc.corners, { color: "#354", weight: 2, fill: false, renderer: canvas, interactive: false }).addTo(layers.grid);
    for (const line of doc.lines) {
      L.polyline(line, { color: "#7a8a7a", weight: 0.5, opacity: 0.6, renderer: canvas, interactive: false }).addTo(layers.grid);
    }
    if (doc.search_area) {
      L.polygon([doc.search_area.exterior, ...doc.search_area.holes], {
        color: "#2b6a2b", weight: 2, fillOpacity: 0.04, renderer: canvas, interactive: false,
      }).addTo(layers.grid);
    }
    L.circleMarker(doc.start, { radius: 6, color: "#000", fillColor: "#fff", fillOpacity: 1, renderer: canvas })
      .bindTooltip("launch").addTo(layers.grid);
    // Exact estimates are the hotspots themselves (drawn from the frames); uncertain ones
    // are drawn here with their 1-sigma circle.
    for (const e of doc.estimates.filter((e) => e.sigma_m > 0 || e.p_exists < 1)) {
      L.circle([e.lat, e.lon], {
        radius: Math.max(e.sigma_m, 1), color: "#c77d00", weight: 1, dashArray: "4 3",
        fillOpacity: 0.08 * e.p_exists, renderer: canvas, interactive: false,
      }).addTo(layers.estimates);
      L.circleMarker([e.lat, e.lon], { radius: 3, color: "#c77d00", weight: 1, fillOpacity: 0.6, renderer: canvas })
        .bindTooltip(`estimate ${e.index}: weight ${e.weight}` +
          (e.sigma_m > 0 ? `, ±${e.sigma_m} m` : "") + (e.p_exists < 1 ? `, p ${e.p_exists}` : ""))
        .addTo(layers.estimates);
    }
    map.fitBounds(L.latLngBounds(doc.corners), { padding: [12, 12] });
    drawLegend(doc.estimates.some((e) => e.sigma_m > 0 || e.p_exists < 1));
  }

  // What every mark on the map is; a search's or a payload's own marks only where there is one.
  const SYMBOLS = [
    ["vehicle", "vehicle, pointing along its heading (colour: its role)", null],
    ["id", "its sysid, beside it", null],
    ["trail", "its trail (last 60 positions)", null],
    ["setpoint", "dashed line to its current setpoint", null],
    ["launch", "launch point", null],
    ["open", "hotspot, no sensor yet", null],
    ["placed", "hotspot, sensor placed", null],
    ["drop", "sensor released here (the drop point)", "payload"],
    ["estimate", "estimate and its 1-sigma circle", "search"],
    ["detection", "detection (ring)", "search"],
    ["coverage", "heat: coverage, entries per cell", null],
    ["posterior", "heat: posterior, a listed hotspot still unfound here", "search"],
  ];

  function legendEntry(name, symbol, text) {
    const item = document.createElement("span");
    item.className = "entry";
    item.dataset.symbol = name;
    item.append(symbol, text);
    return item;
  }

  function drawLegend(searching) {
    state.legendSearching = searching;
    const legend = el("legend");
    legend.textContent = "";
    const heading = (text) => {
      const h = document.createElement("h3");
      h.textContent = text;
      legend.append(h);
    };
    heading("on the map");
    for (const [name, text, only] of SYMBOLS) {
      if (only === "search" && !searching) continue;
      if (only === "payload" && !(state.mission && state.mission.payload)) continue;
      const sym = document.createElement("span");
      sym.className = "sym sym-" + name;
      if (name === "id") sym.textContent = "3";
      legend.append(legendEntry(name, sym, text));
    }
    heading("roles (vehicle colour)");
    for (const [role, colour] of ROLE_COLOURS) {
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = colour;
      legend.append(legendEntry("role", sw, role));
    }
  }

  // -- frames: applied as they come ---------------------------------------------------------

  function applyFrame(frame) {
    const t0 = performance.now();
    state.lastFrame = frame;
    el("phase").textContent = frame.phase;
    el("clock").textContent = "t " + fmtClock(frame.t_s);
    if (frame.coverage) showCount(frame.coverage);
    const seen = new Set();
    for (const v of vehicleViews(frame.vehicles)) {
      seen.add(v.key);
      updateVehicle(v);
    }
    for (const [key, entry] of state.vehicles) {
      if (!seen.has(key)) removeVehicle(key, entry);
    }
    if (frame.hotspots) drawHotspots(frame.hotspots);
    if (frame.detections) drawDetections(frame.detections);
    if (frame.drops) drawDrops(frame.drops);
    drawLayers(frame);
    state.frames += 1;
    const dt = performance.now() - t0;
    state.frameTimesMs.push(dt);
    if (state.frameTimesMs.length > 1000) state.frameTimesMs.shift();
    performance.measure("bee-frame", { start: t0, duration: dt });
  }

  // The frame's vehicles come as columns (docs/MAP.md): one view object per vehicle, as the
  // table and the map read it.
  function vehicleViews(c) {
    const lat0 = Math.round(c.origin[0] * 1e7), lon0 = Math.round(c.origin[1] * 1e7);
    const tenth = (x) => (x === null ? null : x / 10);
    return c.sysid.map((sysid, i) => {
      const [mode, armed, role] = c.states[c.state[i]];
      const placed = c.lat[i] !== null && c.lon[i] !== null;
      const lat = placed ? (lat0 + c.lat[i]) / 1e7 : null, lon = placed ? (lon0 + c.lon[i]) / 1e7 : null;
      const aimed = placed && c.setpoint_dlat[i] !== null;
      const v = {
        key: String(sysid), sysid, lat, lon, heading_deg: c.heading_deg[i], rel_alt_m: c.rel_alt_m[i],
        battery_pct: c.battery_pct[i], mode, armed, role, link_pct: c.link_pct[i],
        link_age_s: tenth(c.link_age_ds[i]),
        setpoint: aimed ? [lat + c.setpoint_dlat[i] / 1e6, lon + c.setpoint_dlon[i] / 1e6] : null,
      };
      if (c.sortie && c.sortie[i] !== null) {
        v.sortie = c.sortie[i];
        v.sensors_left = c.sensors_left[i];
        v.awaiting_reload = c.awaiting_reload[i] === 1;
      }
      return v;
    });
  }

  function showCount(coverage) {
    const chip = el("coverage");
    if (coverage.text === undefined) {
      chip.textContent = `covered ${coverage.covered}/${coverage.total} hotspots`;
      chip.title = "hotspots a vehicle has passed over (sensor placed)";
      return;
    }
    // A search: counted as fly's closing line counts it, never estimates plus detections;
    // beside it, how likely a hotspot still hides (the survey ends below 1 - confidence).
    chip.textContent = coverage.text;
    if (coverage.residual_p !== undefined) {
      const residual = el("residual");
      residual.hidden = false;
      const pct = 100 * coverage.residual_p;
      residual.textContent = `residual ${pct >= 10 ? pct.toFixed(0) : pct.toPrecision(2)} %`;
    }
    chip.title = coverage.n_true === null
      ? "hotspots the cameras detected, those with a sensor, and the experts' estimates resolved (a detection attributed, or given up)"
      : "true hotspots with a sensor and found, and the experts' estimates resolved (a detection attributed, or given up)";
    if (!state.legendSearching) drawLegend(true);
  }

  function drawLayers(frame) {
    if (frame.heat) heatOverlay = drawHeat(heatOverlay, frame.heat, "coverage (entries per cell)", [255, 80, 0]);
    if (frame.posterior) posteriorOverlay = drawHeat(posteriorOverlay, frame.posterior, "posterior (listed hotspot still unfound here)", [90, 0, 200]);
  }

  function trianglePoints(lat, lon, headingDeg) {
    const p = map.latLngToLayerPoint([lat, lon]);
    const a = ((headingDeg === null ? 0 : headingDeg) * Math.PI) / 180;
    // Layer y grows southwards; heading is clockwise from north.
    const pts = [[0, -9], [5.5, 6], [-5.5, 6]].map(([x, y]) => {
      const rx = x * Math.cos(a) - y * Math.sin(a);
      const ry = x * Math.sin(a) + y * Math.cos(a);
      return map.layerPointToLatLng([p.x + rx, p.y + ry]);
    });
    return pts;
  }

  function updateVehicle(v) {
    let entry = state.vehicles.get(v.key);
    if (!entry) {
      entry = { points: [], marker: null, label: null, trail: null, setpoint: null, line: null, row: makeRow(v) };
      state.vehicles.set(v.key, entry);
    }
    entry.view = v;
    const colour = colourOf(v.role);
    if (v.lat !== null && v.lon !== null) {
      const last = entry.points[entry.points.length - 1];
      if (!last || last[0] !== v.lat || last[1] !== v.lon) {
        entry.points.push([v.lat, v.lon]);
        if (entry.points.length > TRAIL_POINTS) entry.points.shift();
      }
      const tri = trianglePoints(v.lat, v.lon, v.heading_deg);
      if (!entry.marker) {
        entry.marker = L.polygon(tri, { renderer: canvas, weight: 1, color: "#000", fillOpacity: 0.9 })
          .bindTooltip("").addTo(layers.vehicles);
        entry.marker.on("click", () => selectVehicle(v.key));
        const text = document.createElement("span");
        text.textContent = v.key;
        // Up and right of the triangle, clear of its trail behind it.
        entry.label = L.marker([v.lat, v.lon], {
          icon: L.divIcon({ className: "vehicle-id", html: text, iconSize: null, iconAnchor: [-7, 16] }),
          interactive: false, keyboard: false,
        }).addTo(layers.ids);
        entry.trail = L.polyline(entry.points, { renderer: canvas, weight: 1.5, opacity: 0.55, interactive: false })
          .addTo(layers.trails);
      } else {
        entry.marker.setLatLngs(tri);
        entry.label.setLatLng([v.lat, v.lon]);
        entry.trail.setLatLngs(entry.points);
      }
      entry.marker.setStyle({ fillColor: colour });
      entry.trail.setStyle({ color: colour });
      entry.marker.setTooltipContent(`${v.key}: ${v.role}, ${v.mode}, ${fmt(v.rel_alt_m, 1)} m`);
    }
    if (v.setpoint && v.lat !== null) {
      if (!entry.setpoint) {
        entry.setpoint = L.circleMarker(v.setpoint, { renderer: canvas, radius: 3, weight: 1, fill: false, interactive: false })
          .addTo(layers.setpoints);
        entry.line = L.polyline([[v.lat, v.lon], v.setpoint], { renderer: canvas, weight: 1, dashArray: "3 3", interactive: false })
          .addTo(layers.setpoints);
      } else {
        entry.setpoint.setLatLng(v.setpoint);
        entry.line.setLatLngs([[v.lat, v.lon], v.setpoint]);
      }
      entry.setpoint.setStyle({ color: colour });
      entry.line.setStyle({ color: colour });
    } else if (entry.setpoint) {
      layers.setpoints.removeLayer(entry.setpoint);
      layers.setpoints.removeLayer(entry.line);
      entry.setpoint = entry.line = null;
    }
    updateRow(entry.row, v, colour);
  }

  function removeVehicle(key, entry) {
    for (const layer of [entry.marker, entry.label, entry.trail, entry.setpoint, entry.line]) {
      if (layer) layer.remove();
    }
    entry.row.remove();
    state.vehicles.delete(key);
  }

  function redrawVehicleShapes() {
    for (const entry of state.vehicles.values()) {
      const v = entry.view;
      if (entry.marker && v.lat !== null) entry.marker.setLatLngs(trianglePoints(v.lat, v.lon, v.heading_deg));
    }
  }
  map.on("zoomend", redrawVehicleShapes);

  function makeRow(v) {
    const tr = document.createElement("tr");
    tr.dataset.key = v.key;
    for (const cls of ["id", "role", "mode", "alt", "batt", "link", "age"]) {
      const td = document.createElement("td");
      td.className = cls;
      tr.append(td);
    }
    const actions = document.createElement("td");
    actions.className = "actions operator-only";
    for (const [label, command] of [["RTL", "rtl"], ["Land", "land"], ["Rejoin", "rejoin"]]) {
      const b = document.createElement("button");
      b.textContent = label;
      b.dataset.command = command;
      b.addEventListener("click", (ev) => {
        ev.stopPropagation();
        sendCommand({ command, sysid: v.sysid, vehicle: v.key });
      });
      actions.append(b);
    }
    tr.append(actions);
    tr.addEventListener("click", () => selectVehicle(v.key));
    const body = el("vehicles").tBodies[0];
    const after = [...body.rows].find((row) => compareKeys(row.dataset.key, v.key) > 0);
    body.insertBefore(tr, after || null);
    return tr;
  }

  function compareKeys(a, b) {
    const na = Number(a), nb = Number(b);
    if (!isNaN(na) && !isNaN(nb)) return na - nb;
    return a < b ? -1 : a > b ? 1 : 0;
  }

  function updateRow(tr, v, colour) {
    const c = tr.cells;
    // Built node by node: the page's CSP takes no inline style attributes.
    const sw = document.createElement("span");
    sw.className = "swatch";
    sw.style.background = colour;
    c[0].replaceChildren(sw, document.createTextNode(v.key));
    c[1].textContent = v.role;
    c[1].title = v.role;
    if (v.sortie !== undefined) {
      // A job of sorties: under the role, as "disarmed" goes under the mode.
      const note = document.createElement("span");
      note.className = "sortie";
      note.textContent = `sortie ${v.sortie}, ${v.sensors_left} left`;
      note.title = "this sortie (from 1) and the sensors the vehicle still carries";
      c[1].append(note);
    }
    showReloaded(tr, v);
    // Disarmed goes on a line of its own: a long mode string grows the row, never the table.
    c[2].textContent = v.mode;
    c[2].title = v.mode + (v.armed ? ", armed" : ", disarmed");
    if (!v.armed) {
      const note = document.createElement("span");
      note.className = "disarmed";
      note.textContent = "disarmed";
      c[2].append(note);
    }
    c[3].textContent = fmt(v.rel_alt_m, 1);
    c[4].textContent = fmt(v.battery_pct, 0);
    c[5].textContent = fmt(v.link_pct, 0);
    c[6].textContent = fmt(v.link_age_s, 1);
  }

  // Only on a vehicle swapped and waiting for the crew (confirm_swap): the MQTT `reloaded`.
  function showReloaded(tr, v) {
    const actions = tr.querySelector("td.actions");
    let b = actions.querySelector('button[data-command="reloaded"]');
    if (!v.awaiting_reload) {
      if (b) b.remove();
      return;
    }
    if (b) return;
    b = document.createElement("button");
    b.textContent = "Reloaded";
    b.dataset.command = "reloaded";
    b.className = "reloaded";
    b.title = "the crew has swapped its battery and reloaded its sensors: fly the next sortie";
    b.addEventListener("click", (ev) => {
      ev.stopPropagation();
      sendCommand({ command: "reloaded", sysid: v.sysid, vehicle: v.key });
    });
    actions.append(b);
  }

  function selectVehicle(key) {
    for (const row of el("vehicles").tBodies[0].rows) row.classList.toggle("selected", row.dataset.key === key);
    const entry = state.vehicles.get(key);
    if (entry && entry.view.lat !== null) map.panTo([entry.view.lat, entry.view.lon]);
  }

  // Layers that change rarely are redrawn only when they did: a frame with 250 vehicles must
  // stay cheap for a phone.
  const drawn = {};
  function changed(name, value) {
    const text = JSON.stringify(value);
    if (drawn[name] === text) return false;
    drawn[name] = text;
    return true;
  }

  function drawHotspots(hotspots) {
    state.hotspots = hotspots;
    if (!changed("hotspots", [hotspots, state.role, state.replay])) return;
    layers.hotspots.clearLayers();
    hotspots.forEach((h, index) => {
      const marker = L.circleMarker([h.lat, h.lon], {
        renderer: canvas, radius: 5 + Math.min(4, h.weight), weight: 2,
        color: h.covered ? "#176b2c" : "#8a6d00", fillColor: h.covered ? "#3ccf66" : "#f7dc6f", fillOpacity: 0.85,
      });
      const text = `hotspot ${index}: weight ${h.weight}, ${h.covered ? "sensor placed" : "not yet covered"}`;
      marker.bindTooltip(text);
      if (state.role === "operator" && !state.replay) {
        const div = document.createElement("div");
        div.textContent = text + " ";
        const b = document.createElement("button");
        b.textContent = "Remove";
        b.className = "remove-hotspot";
        b.addEventListener("click", () => { sendCommand({ command: "remove_hotspot", index }); map.closePopup(); });
        div.append(b);
        marker.bindPopup(div);
      }
      marker.addTo(layers.hotspots);
    });
  }

  // A drop is where the vehicle was at the release's ACK: beside its hotspot, not on it.
  function drawDrops(drops) {
    if (!changed("drops", drops)) return;
    layers.drops.clearLayers();
    for (const d of drops) {
      // Leaflet positions the icon by its transform: the diamond is turned inside it.
      const shape = document.createElement("span");
      shape.className = "sym-drop";
      L.marker([d.lat, d.lon], {
        icon: L.divIcon({ className: "drop-marker", html: shape, iconSize: [11, 11] }), keyboard: false,
      }).bindTooltip(`sensor released (hotspot ${d.row})`).addTo(layers.drops);
    }
  }

  function drawDetections(detections) {
    if (!changed("detections", detections)) return;
    layers.detections.clearLayers();
    for (const d of detections) {
      L.circleMarker(d, { renderer: canvas, radius: 3, color: "#6a1b9a", weight: 2, fill: false })
        .bindTooltip("detection").addTo(layers.detections);
    }
  }

  function drawHeat(overlay, heat, name, rgb) {
    const fresh = changed(name, heat.data);
    if (overlay && !fresh) return overlay;
    const c = document.createElement("canvas");
    c.width = heat.width;
    c.height = heat.height;
    const ctx = c.getContext("2d");
    const img = ctx.createImageData(heat.width, heat.height);
    const bytes = atob(heat.data);
    for (let row = 0; row < heat.height; row++) {
      // Row 0 of the grid is its southern edge; row 0 of an image is its top.
      const src = (heat.height - 1 - row) * heat.width;
      for (let col = 0; col < heat.width; col++) {
        const v = bytes.charCodeAt(src + col);
        const o = (row * heat.width + col) * 4;
        img.data[o] = rgb[0]; img.data[o + 1] = rgb[1]; img.data[o + 2] = rgb[2];
        img.data[o + 3] = v === 0 ? 0 : 40 + Math.round(v * 0.6);
      }
    }
    ctx.putImageData(img, 0, 0);
    const url = c.toDataURL();
    if (overlay) {
      overlay.setUrl(url);
      return overlay;
    }
    const created = L.imageOverlay(url, L.latLngBounds(state.mission.corners), {
      opacity: 0.7, interactive: false, className: "pixelated",
    });
    overlaysControl.addOverlay(created, name);
    created.addTo(map);
    return created;
  }

  // -- commands --------------------------------------------------------------------------------

  function sendCommand(body) {
    if (!state.ws || state.ws.readyState !== WebSocket.OPEN) {
      noteAck({ id: null, command: body.command, accepted: false, reason: "not connected" });
      return;
    }
    state.commandSeq += 1;
    const id = `map-${Date.now().toString(36)}-${state.commandSeq}`;
    const command = Object.assign({ id }, body);
    delete command.vehicle;
    const li = document.createElement("li");
    li.className = "pending";
    li.dataset.id = id;
    li.textContent = `${body.command}${body.vehicle ? " " + body.vehicle : ""}: sent`;
    el("acks").prepend(li);
    state.ws.send(JSON.stringify({ type: "command", command }));
  }

  function noteAck(ack) {
    state.acks.push(ack);
    let li = ack.id ? el("acks").querySelector(`li[data-id="${CSS.escape(String(ack.id))}"]`) : null;
    if (!li) {
      li = document.createElement("li");
      el("acks").prepend(li);
    }
    li.className = ack.accepted ? "accepted" : "rejected";
    li.textContent = `${ack.command || "?"}: ${ack.accepted ? "accepted" : "rejected"}${ack.reason ? " (" + ack.reason + ")" : ""}`;
  }

  el("cmd-pause").addEventListener("click", () => sendCommand({ command: "pause" }));
  el("cmd-resume").addEventListener("click", () => sendCommand({ command: "resume" }));
  el("cmd-rtl-all").addEventListener("click", () => {
    if (confirm("Every vehicle returns to launch. Send RTL to all?")) sendCommand({ command: "rtl" });
  });
  el("cmd-land-all").addEventListener("click", () => {
    if (confirm("Every vehicle lands where it is. Send LAND to all?")) sendCommand({ command: "land" });
  });
  el("cmd-add-hotspot").addEventListener("click", () => {
    const on = !document.body.classList.contains("adding");
    document.body.classList.toggle("adding", on);
    el("cmd-add-hotspot").classList.toggle("armed", on);
  });
  map.on("click", (ev) => {
    if (!document.body.classList.contains("adding")) return;
    document.body.classList.remove("adding");
    el("cmd-add-hotspot").classList.remove("armed");
    sendCommand({ command: "add_hotspot", lat: +ev.latlng.lat.toFixed(7), lon: +ev.latlng.lng.toFixed(7) });
  });

  function setRole(role) {
    state.role = role;
    document.body.classList.toggle("viewer", role !== "operator" || state.replay);
    el("whoami").textContent = state.replay ? "replay" : role === "operator" ? "operator" : "viewer (read-only)";
  }

  // -- live: one WebSocket, reconnected with back-off --------------------------------------

  function connect(delayMs) {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    // The token, if one is needed, is in the page's cookie: never in a URL.
    const ws = new WebSocket(`${proto}//${location.host}/ws`);
    state.ws = ws;
    ws.onopen = () => { el("link").textContent = "online"; el("link").className = "chip online"; delayMs = 500; };
    ws.onclose = () => {
      state.ws = null;
      if (state.ended) return;
      el("link").textContent = "offline";
      el("link").className = "chip offline";
      setTimeout(() => connect(Math.min(delayMs * 2, 5000)), delayMs);
    };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "hello") setRole(msg.role);
      else if (msg.type === "end") {
        // The ground station finished the flight: the page keeps its last picture.
        state.ended = true;
        el("link").textContent = "flight over";
        el("link").className = "chip";
        document.body.classList.add("viewer");
      }
      else if (msg.type === "frame") applyFrame(msg);
      else if (msg.type === "ack") noteAck(msg);
    };
  }

  // -- replay: the whole timeline, played in the page -----------------------------------------

  function startReplay(timeline) {
    state.replay = true;
    setRole("viewer");
    el("timeline").hidden = false;
    el("link").textContent = "replay";
    el("link").className = "chip online";
    const end = timeline.length ? timeline[timeline.length - 1].t_s : 0;
    const scrub = el("tl-scrub");
    scrub.max = String(end);
    let t = 0, playing = false, lastWall = null, shown = -1, heatShown = -1;
    // Only some frames carry the heat layer: each frame shows the latest one before it.
    const heatAt = [];
    timeline.forEach((f, i) => heatAt.push(f.heat ? i : i ? heatAt[i - 1] : -1));
    function frameAt(time) {
      let lo = 0, hi = timeline.length - 1;
      while (lo < hi) {
        const mid = (lo + hi + 1) >> 1;
        if (timeline[mid].t_s <= time) lo = mid; else hi = mid - 1;
      }
      return lo;
    }
    function show(time) {
      t = Math.max(0, Math.min(end, time));
      scrub.value = String(t);
      el("tl-time").textContent = `${fmtClock(t)} / ${fmtClock(end)}`;
      const i = frameAt(t);
      if (i !== shown && timeline.length) {
        shown = i;
        applyFrame(timeline[i]);
        const h = heatAt[i];
        if (h >= 0 && h !== heatShown) {
          heatShown = h;
          if (h !== i) drawLayers(timeline[h]);
        }
      }
    }
    function tick(now) {
      if (playing) {
        if (lastWall !== null) show(t + ((now - lastWall) / 1000) * Number(el("tl-speed").value));
        lastWall = now;
        if (t >= end) { playing = false; el("tl-play").textContent = "Play"; }
      }
      requestAnimationFrame(tick);
    }
    el("tl-play").addEventListener("click", () => {
      playing = !playing;
      lastWall = null;
      if (playing && t >= end) show(0);
      el("tl-play").textContent = playing ? "Pause" : "Play";
    });
    scrub.addEventListener("input", () => show(Number(scrub.value)));
    state.seek = show;
    show(0);
    requestAnimationFrame(tick);
  }

  // -- start ----------------------------------------------------------------------------------

  if (window.BEE_STATIC) {
    // A report's page, opened from disk: the final map, no server.
    state.replay = true;
    drawMission(window.BEE_STATIC.mission);
    setRole("viewer");
    el("link").textContent = "report";
    applyFrame(window.BEE_STATIC.frame);
  } else {
    fetch("mission.json")
      .then((r) => r.json())
      .then((doc) => {
        drawMission(doc);
        if (!doc.replay) return connect(500);
        return fetch("timeline.json").then((r) => r.json()).then(startReplay);
      });
  }
})();

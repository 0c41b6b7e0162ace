// octofarm dashboard: one script for every page, no framework, no build step.
// Pages get their data pushed as server-sent events (/events/...); nothing polls.
// window.octofarm holds what the page has seen, for people poking at it and for tests.
"use strict";
(function () {
  const page = document.body.dataset.page;
  const state = (window.octofarm = { page: page, messages: 0, history: [], rowsDrawn: 0, job: null });
  const $ = (id) => document.getElementById(id);

  function esc(s) {
    return String(s == null ? "" : s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
  }
  function dur(ms) {
    if (ms == null) return "–";
    const s = ms / 1000;
    if (s < 1) return ms + " ms";
    if (s < 60) return s.toFixed(1) + " s";
    const m = Math.floor(s / 60);
    if (m < 60) return m + " min " + Math.round(s - 60 * m) + " s";
    return Math.floor(m / 60) + " h " + (m % 60) + " min";
  }
  function ago(ms) {
    return ms < 1000 ? "just now" : dur(ms) + " ago";
  }
  function clock(ageMs) {
    const d = new Date(Date.now() - ageMs);
    return d.toLocaleTimeString([], { hour12: false });
  }
  function bar(frac, cls) {
    const pct = Math.max(0, Math.min(1, frac || 0)) * 100;
    return '<span class="bar ' + (cls || "") + '"><div style="width:' + pct.toFixed(1) + '%"></div></span>';
  }
  function badge(s) {
    return '<span class="state ' + esc(s) + '">' + esc(s) + "</span>";
  }
  function big(n) {
    if (n >= 1e9) return (n / 1e9).toFixed(2) + " G";
    if (n >= 1e6) return (n / 1e6).toFixed(2) + " M";
    if (n >= 1e3) return (n / 1e3).toFixed(1) + " k";
    return String(n);
  }

  // Open an event stream; `onmsg(data)` for every `name` event. Returns the EventSource.
  function follow(url, name, onmsg) {
    const conn = $("conn");
    const es = new EventSource(url);
    es.addEventListener("open", () => { conn.textContent = "live"; conn.classList.add("live"); });
    es.addEventListener("error", () => {
      if (es.readyState !== EventSource.CLOSED) { conn.textContent = "reconnecting…"; conn.classList.remove("live"); }
    });
    es.addEventListener(name, (e) => { state.messages++; onmsg(JSON.parse(e.data)); });
    return es;
  }

  function renderJobs(jobs) {
    const body = $("jobs").tBodies[0];
    if (!jobs.length) {
      body.innerHTML = '<tr><td colspan="8" class="muted">no jobs yet</td></tr>';
      return;
    }
    body.innerHTML = jobs.map((j) =>
      '<tr data-job="' + j.id + '">' +
      '<td><a href="/jobs/' + j.id + '">' + j.id + "</a></td>" +
      "<td>" + esc(j.scene) + "</td>" +
      '<td class="num">' + j.width + "×" + j.height + "</td>" +
      "<td>" + clock(j.age_ms) + "</td>" +
      "<td>" + badge(j.state) + "</td>" +
      "<td>" + bar(j.rows_done / j.rows_total) + j.rows_done + "/" + j.rows_total + "</td>" +
      '<td class="num">' + dur(j.wall_ms) + "</td>" +
      "<td>" + (j.image ? '<a href="' + j.image + '">PNG</a>' : '<span class="muted">–</span>') + "</td>" +
      "</tr>").join("");
  }

  function renderFarm(f) {
    state.farm = f;
    $("farm-note").textContent = f.workers.length + " workers registered; a worker silent for " + dur(f.lease_timeout_ms) + " is lost and its tasks go to the others.";
    const loops = (f.lost || []).filter((l) => l.crash_looping);
    const cl = $("crash-loops");
    cl.hidden = !loops.length;
    cl.textContent = loops.map((l) => "worker " + l.name + " has lost " + l.registrations + " registrations in the last " + dur(f.lost_window_ms) + ": crash-looping").join(". ");
    const body = $("workers").tBodies[0];
    if (!f.workers.length) {
      body.innerHTML = '<tr><td colspan="7" class="muted">no workers have registered</td></tr>';
      return;
    }
    body.innerHTML = f.workers.map((w) =>
      '<tr data-worker="' + w.id + '">' +
      "<td>" + esc(w.name) + ' <span class="muted">#' + w.id + (w.pid ? " pid " + w.pid : "") + "</span></td>" +
      '<td class="num">' + (w.threads || "?") + "</td>" +
      "<td>" + badge(w.state) + "</td>" +
      "<td>" + (w.tasks.length ? w.tasks.map((t) => '<a href="/jobs/' + t.job + '">job ' + t.job + "</a> rows " + t.y0 + "–" + (t.y1 - 1)).join(", ") : '<span class="muted">–</span>') + "</td>" +
      '<td class="num">' + w.rows + "</td>" +
      "<td>" + bar(w.busy_share, "busy") + (100 * w.busy_share).toFixed(0) + "%</td>" +
      "<td>" + ago(w.last_seen_ms) + "</td>" +
      "</tr>").join("");
  }

  // The job page: draw each block of finished rows into the canvas as it arrives.
  function jobPage(id) {
    const canvas = $("preview");
    const ctx = canvas.getContext("2d");
    let sized = false;
    const drawn = new Set();
    const es = follow("/events/jobs/" + id, "progress", (msg) => {
      const j = msg.job;
      state.job = j;
      if (!sized) {
        canvas.width = j.width;
        canvas.height = j.height;
        canvas.style.width = Math.min(640, Math.max(480, j.width)) + "px";
        sized = true;
      }
      for (const r of msg.rows) {
        const rgb = atob(r.rgb);
        const h = r.y1 - r.y0;
        const img = ctx.createImageData(j.width, h);
        for (let i = 0, p = 0; i < rgb.length; i += 3, p += 4) {
          img.data[p] = rgb.charCodeAt(i);
          img.data[p + 1] = rgb.charCodeAt(i + 1);
          img.data[p + 2] = rgb.charCodeAt(i + 2);
          img.data[p + 3] = 255;
        }
        ctx.putImageData(img, 0, r.y0);
        for (let y = r.y0; y < r.y1; y++) drawn.add(y);
      }
      state.rowsDrawn = drawn.size;
      state.history.push(drawn.size);
      document.title = "Job " + id + " · " + j.state + " · octofarm";
      $("scene").textContent = j.scene + " · " + j.width + "×" + j.height;
      const st = $("state");
      st.textContent = j.state;
      st.className = "state " + j.state;
      $("bar-fill").style.width = (100 * j.rows_done / j.rows_total).toFixed(1) + "%";
      $("rows").textContent = j.rows_done + " / " + j.rows_total;
      $("rate").textContent = j.rows_per_second ? j.rows_per_second.toFixed(1) + " rows/s" : "–";
      $("eta").textContent = j.eta_s != null ? dur(Math.round(1000 * j.eta_s)) : (j.final ? "done" : "–");
      $("wall").textContent = dur(j.wall_ms);
      $("active").textContent = j.active_workers;
      $("rays").textContent = big(j.rays);
      $("eu").textContent = j.effective_utilisation != null ? (100 * j.effective_utilisation).toFixed(0) + "%" : "–";
      const lost = j.lost_workers || [];
      $("lost").textContent = lost.length
        ? lost.reduce((n, l) => n + l.registrations, 0) + " (" + lost.map((l) => l.name + " ×" + l.registrations).join(", ") + ")"
        : "none";
      const err = $("error");
      err.hidden = !j.error;
      err.textContent = j.error || "";
      $("links").innerHTML = j.image ? '<a href="' + j.image + '" id="png">Download the PNG</a>' : "";
      $("cancel").disabled = j.final;
      $("shares").tBodies[0].innerHTML = j.workers.map((w) =>
        "<tr><td>" + esc(w.name) + '</td><td class="num">' + w.rows + '</td><td class="num">' + w.tasks +
        '</td><td class="num">' + dur(w.busy_ms) + "</td><td>" + bar(w.rows / j.rows_total) + (100 * w.rows / j.rows_total).toFixed(0) + "%</td></tr>").join("");
      if (j.final) {
        // The server ends the stream after a final state; do not reconnect.
        es.close();
        state.done = true;
        $("conn").textContent = j.state;
        $("conn").classList.remove("live");
      }
    });
  }

  if (page === "jobs") follow("/events/jobs", "jobs", renderJobs);
  else if (page === "farm") follow("/events/farm", "farm", renderFarm);
  else if (page === "job") jobPage(document.body.dataset.job);
})();

"use strict";
// The audit log (admins): the newest audit rows, refreshed every 5 s.
(async function () {
  const G = window.gluedose;
  await G.loadMe();
  document.getElementById("top").append(G.header("Audit log"));
  const tbody = document.querySelector('[data-testid="audit-log"] tbody');
  async function load() {
    const r = await fetch("/api/audit?limit=500", {credentials: "same-origin"});
    if (!r.ok) return;
    const rows = (await r.json()).rows;
    tbody.replaceChildren(...rows.map((a) => G.el("tr", {class: a.result === "Good" ? "" : "refused", testid: "audit-row"},
      G.el("td", {}, String(a.id)), G.el("td", {}, new Date(a.wall * 1000).toLocaleString()),
      G.el("td", {}, a.user), G.el("td", {}, a.role), G.el("td", {}, a.client), G.el("td", {}, a.target),
      G.el("td", {}, a.old), G.el("td", {}, a.new), G.el("td", {}, a.result))));
  }
  await load();
  setInterval(load, 5000);
})();

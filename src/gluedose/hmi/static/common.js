"use strict";
// Shared by every page: the session (user, role, CSRF token) and the JSON API calls.
const G = window.gluedose = window.gluedose || {};

G.me = null;

G.loadMe = async function () {
  const r = await fetch("/api/me", {credentials: "same-origin"});
  if (r.status === 401) { location.assign("/login"); throw new Error("not logged in"); }
  G.me = await r.json();
  return G.me;
};

// POST JSON with the session's CSRF token; returns {status, body}.
G.post = async function (path, doc) {
  const r = await fetch(path, {
    method: "POST", credentials: "same-origin",
    headers: {"Content-Type": "application/json", "X-CSRF-Token": G.me ? G.me.csrf : ""},
    body: JSON.stringify(doc),
  });
  if (r.status === 401) { location.assign("/login"); }
  const body = await r.json().catch(() => ({}));
  return {status: r.status, body: body};
};

G.write = function (target, value) { return G.post("/api/write", {target: target, value: value}); };

G.logout = async function () { await G.post("/api/logout", {}); location.assign("/login"); };

G.el = function (tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "testid") e.dataset.testid = v;
    else if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
};

G.fmt = function (v, digits) {
  if (v === null || v === undefined || Number.isNaN(v)) return "—";
  if (typeof v !== "number") return String(v);
  return v.toFixed(digits === undefined ? 3 : digits);
};

G.header = function (title) {
  const me = G.me;
  const nav = G.el("nav", {},
    G.el("a", {href: "/"}, "Operation"),
    me.rights.recipes ? G.el("a", {href: "/recipes", testid: "nav-recipes"}, "Recipes") : null,
    me.rights.audit ? G.el("a", {href: "/audit", testid: "nav-audit"}, "Audit log") : null);
  const who = G.el("span", {class: "who", testid: "user"}, me.user + " (" + me.role + ")");
  const out = G.el("button", {class: "small", testid: "logout", onclick: G.logout}, "Log out");
  return G.el("header", {}, G.el("h1", {}, title), nav, G.el("span", {class: "spacer"}), who, out);
};

"use strict";
document.getElementById("login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = ev.target;
  const err = document.querySelector('[data-testid="login-error"]');
  err.textContent = "";
  const btn = f.querySelector("button");
  btn.disabled = true;
  try {
    const r = await fetch("/api/login", {
      method: "POST", credentials: "same-origin",
      headers: {"Content-Type": "application/json"},
      body: JSON.stringify({user: f.user.value, password: f.password.value}),
    });
    const body = await r.json().catch(() => ({}));
    if (r.ok && body.ok) { location.assign("/"); return; }
    err.textContent = body.error || ("login failed (" + r.status + ")");
  } catch (e) {
    err.textContent = "the HMI server is not reachable";
  } finally {
    btn.disabled = false;
  }
});

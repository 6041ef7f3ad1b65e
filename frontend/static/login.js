/* The log-in page: POST /auth/login sets the session cookie, then on to ?next (or /). */
"use strict";

(function () {
  const form = document.getElementById("login-form");
  const error = document.getElementById("login-error");
  const params = new URLSearchParams(location.search);
  const next = params.get("next");
  const target = next && next.startsWith("/") && !next.startsWith("//") ? next : "/";

  // Already logged in: straight on.
  api("/auth/me", { noRedirect: true }).then(() => location.replace(target)).catch(() => {});

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    error.classList.add("hidden");
    const button = document.getElementById("login-submit");
    button.disabled = true;
    try {
      await api("/auth/login", {
        method: "POST", noRedirect: true,
        json: { name: form.name.value.trim(), password: form.password.value },
      });
      location.replace(target);
    } catch (e) {
      error.textContent = e.status === 401 || e.status === 403 ? "Wrong name or password."
        : e.status === 429 ? "Too many attempts; wait a minute and try again." : e.message;
      error.classList.remove("hidden");
      button.disabled = false;
    }
  });
})();

// Live progress of a job page: poll the job's JSON and reload the page when it is over.
(function () {
  const state = document.getElementById("state");
  if (!state || state.dataset.final === "true") return;
  const progress = document.getElementById("progress");
  const url = "/api/v1/jobs/" + state.dataset.job;
  async function poll() {
    try {
      const response = await fetch(url, { headers: { Accept: "application/json" } });
      if (response.ok) {
        const job = await response.json();
        state.textContent = job.state;
        progress.value = job.progress;
        if (["done", "failed", "cancelled"].includes(job.state)) {
          window.location.reload();
          return;
        }
      }
    } catch (error) { /* the server restarts: try again */ }
    setTimeout(poll, 500);
  }
  setTimeout(poll, 300);
})();

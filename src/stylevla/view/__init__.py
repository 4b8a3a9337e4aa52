"""``stylevla view``: a local, read-only web page over datasets, exports, runs and drive runs.

Design: the style question — do the five styles differ here, and does the model follow the
command — is answered fastest by looking at the five planner futures and the five answers over
the same frame, so the page is built around one sample: its BEV with every style's future and
every run's answers drawn on it, its FPV, its prompt, and each run's factual and counterfactual
answers with their numbers. One module per job:

- ``catalog``: which folders are open (``stylevla.folders`` decides the kind; runs and exports
  bring the export and dataset they name) and the joins between them by sample id;
- ``dataset``, ``export``, ``runs``, ``drive``: one reader per folder kind, each never writing,
  each cached by its files' (size, mtime) so a folder still being written is reread as it grows;
- ``overlay``: ego-frame trajectories to BEV pixels by the renderer's own transform;
- ``markdown``: the tables of a ``report.md``, sortable on the page;
- ``files``: the one check that a requested file lies inside an opened folder, and the cache
  key and JSON read every reader uses;
- ``server``: the FastAPI app (JSON API, the page's static files, folder files) and uvicorn.

The page itself is ``static/index.html`` + ``app.js`` + ``app.css``: plain DOM code, no
framework and nothing fetched from elsewhere, so it works offline (docs/view.md says why).
"""

"""Closed loop (``stylevla drive``): any model drives a scenario, and how it drives is scored.

Design: the stage reads scenarios (``scenarios``) and a model (``eval.runners`` or the project's
planner) and writes DRIVE_DIR; one job per module: ``tracker`` (a plan and how the ego follows
it), ``agents`` (the other road users, replayed or reactive), ``policy`` / ``planner_runner``
(who answers a tick), ``loop`` (the 0.5 s tick loop of one episode), ``metrics`` (per-episode
metrics, the closed-loop score, style order), ``animate`` (the episode's BEV animation),
``run`` (DRIVE_DIR, resumable and parallel) and ``report`` (tables, and ``stylevla report``
beside evaluation runs). Nothing outside the CLI imports this package. docs/closed_loop.md.
"""

"""The job: one video's journey through the stages, and a batch of them.

- :mod:`app.job.lifecycle`: a video's life from plan to database (:class:`app.values.Video`, ``VideoOutcome``).
- :mod:`app.job.plan`: discovery (files under the input folders) and planning (camera, start time, zones).
- :mod:`app.job.driver`: ``process``: claim -> compute -> ingest, one transaction per video, signals, dead runs.
- :mod:`app.job.video_pipeline`: one video's analysis (decode -> detect -> track -> events), no store types.
- :mod:`app.job.worker`: a claimed video in, a result shard out (what every executor runs).
- :mod:`app.job.executors`: who computes: the driver, local processes, or Ray (the ``Executor`` protocol).
- :mod:`app.job.shards`: result shards in staging, with their typed manifest.
- :mod:`app.job.interrupts`: SIGINT/SIGTERM handling.
- :mod:`app.job.reanalysis`, :mod:`app.job.reclassify`, :mod:`app.job.import_tracks`, :mod:`app.job.status`,
  :mod:`app.job.demo`: the other commands that carry videos through stages; :mod:`app.job.cameras`: a camera file
  into the store.

Stages never import from here; this package imports the stages.
"""

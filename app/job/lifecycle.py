"""A video's life in a run, and the one value that says how it ended.

Three types describe a video, whichever command handles it:

- :class:`app.values.Video`: its identity (path, content hash, video id), origin (camera, start of the
  recording), stream facts (frame rate, frame count, size, codec, frames decoded) and the hashes its rows depend
  on. It is the ``videos`` row, minus the processing state. It lives in :mod:`app.values`, below every stage,
  because the reader fills its stream facts (:func:`app.video.reader.probe`), the start time its origin
  (:func:`app.video.start_time.video_origin`) and the store writes it (:func:`app.store.manifest.upsert_video`),
  and none of them may import ``job``. A new stream fact is one field there (plus the line of ``probe`` that
  reads it): the shard manifest and the ``videos`` row carry it on their own.
- :class:`VideoOutcome` (here): what a command did with it, with a :class:`app.values.VideoStatus`.
- :class:`app.job.shards.Shard`: its result shard's manifest, written and read back by that one dataclass.

The batch run (:mod:`app.job.driver`) carries one ``Video`` from end to end, filling it in with
``dataclasses.replace``:

1. plan (:mod:`app.job.plan`): a discovered path becomes ``video_origin(path)`` (camera, start), or an outcome
   ``FAILED`` when its name or sidecar is bad;
2. claim: the driver adds the content hash, size, model and config hashes (:func:`app.job.plan.claimed_video`)
   and claims it (:func:`app.store.manifest.claim_video`: ``PROCESSING``, or ``SKIPPED``/``BUSY``);
3. work (:func:`app.job.worker.run_video_task`, in any process): ``probe`` adds the stream facts, the analysis
   ``frames_decoded``; the video goes into its shard's manifest with the rows;
4. land: the driver reads the shard back (:func:`app.job.shards.read_shard`), takes its stream facts onto the
   claimed video (:meth:`app.values.Video.with_stream`) and stores it ``DONE`` with its rows in one transaction,
   or ``FAILED`` with its error.

``analyze``, ``classify apply`` and ``db import-tracks`` report their videos as ``VideoOutcome`` too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.values import Video, VideoStatus


@dataclass
class VideoOutcome:
    """What a command did with one video.

    ``error`` says why it failed, who holds a busy one, or why it was skipped; ``trace`` is the traceback of an
    internal error (a bug), for the driver's log; ``worker`` is ``host:pid`` of the process that computed it;
    ``disk_full``: its shard could not be written for lack of space (the run stops: no other video would fare
    better). The counts are those of the rows it now has: ``tracks`` and ``points`` (done, imported),
    ``crossings``, ``visits`` and ``movements`` (re-analysed, imported; -1 each when the camera has no camera
    file or the video was skipped by ``analyze``), ``classes_before``/``classes_after`` (tracks per class) and
    ``changed`` (tracks whose class changed) for ``classify apply``. Frames decoded are ``video.frames_decoded``.
    """

    video: Video
    status: VideoStatus
    error: str = ""
    trace: str = ""
    worker: str = ""
    disk_full: bool = False
    tracks: int = 0
    points: int = 0
    crossings: int = 0
    visits: int = 0
    movements: int = 0
    classes_before: dict[str, int] = field(default_factory=dict)
    classes_after: dict[str, int] = field(default_factory=dict)
    changed: int = 0
    wall_s: float = 0.0
    resumed: bool = False
    """Done from a result shard an earlier, killed run had finished in staging (not recomputed)."""
    note: str = ""
    """What a person should know of a done video (one whose file ended early and was kept, ``keep_partial``)."""
    seconds: dict[str, float] = field(default_factory=dict)
    """Wall seconds per stage of a done video: the analysis's (decode, detect, track, analytics, ...), the
    worker's ``tables`` (building its Arrow tables) and ``wall`` (the whole task), and ``database`` (storing
    them)."""

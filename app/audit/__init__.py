"""Audit stage: what a person counted or labelled, read from and written to CSV files at the edges.

- :mod:`~app.audit.manual_counts`: manual counts (a tally board or count app's CSV) into ``manual_counts``, and
  turning-movement counts into ``manual_movement_counts``
- :mod:`~app.audit.labels_csv`: track labels (``video,track_id,class``) in and out of ``track_labels``

The parsing is pure (a file in, validated rows out, or one :class:`app.errors.InputFormatError` naming the row and
the column); the SQL is in :mod:`app.store.audits` and :mod:`app.store.labels`. A file is imported in one
transaction: all its rows or none.
"""

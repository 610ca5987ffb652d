"""Evaluation: predictions + ground truth -> metrics (MOTA/MOTP/IDF1/IDSW/Frag/HOTA for tracks).

The tracking metrics' public API is in :mod:`app.evaluate.mot`; KITTI readers in :mod:`app.evaluate.kitti`.
"""

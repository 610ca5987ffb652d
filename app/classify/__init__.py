"""Vehicle-type classifier learnt from a person's labelled tracks (issue 16): crops, network, training, voting.

The official COCO detector weights have no van class; ``traffic-job ui`` lets a user label a few dozen of their own
tracks, ``classify train`` learns a small CNN on their letterboxed crops, and ``classify apply`` (or ``process
--type-classifier``) re-classes tracks by a confidence-weighted vote over their crops.
"""

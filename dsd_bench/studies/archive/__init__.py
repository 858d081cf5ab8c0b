"""Superseded studies, kept so that their committed results can be reproduced.

* :mod:`~dsd_bench.studies.archive.lighttrack_v1`: LightTrack protocol v1 (``leaderboard/lighttrack_study/``),
  superseded by :mod:`dsd_bench.studies.lighttrack`.
"""

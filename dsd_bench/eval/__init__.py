"""Evaluation: episode records, the run harness, statistics, tables and plots."""

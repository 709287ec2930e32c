"""Batch jobs: a resumable JSON-lines batch and its distributed shares."""

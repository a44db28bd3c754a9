"""Datasets of many sequences: configs, plans, worker processes, Ray, shards, merge, validate and previews."""

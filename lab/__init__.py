"""Offline work: training, evaluation, tuning and benchmarks, apart from what runs on a robot.

One episode loop (`lab.episodes`), one seed policy (`lab.seeds`), one track-to-truth
matcher (`lab.match`), one set of judges (`lab.judge`); `lab.entries` names every
`team train|eval|bench` entry. Nothing under team/ or agents/ imports this package; the
`team` CLI alone dispatches to it, lazily, by name. Every entry prints one JSON object on
stdout; progress goes to stderr.
"""

"""The operator console: the team's key space mirrored into one rerun recording.

The console subscribes to what the monitors and the simulator publish and logs
it to rerun with a blueprint laid out for the operator (wide view with boxes,
ROI and warning; the E chart with the threshold; the local view with the merged
ROI; a top-down site map; the agents' status). Entity paths follow the keys.

It only watches: it never publishes on the team's keys, and it never slows the
team (thin callbacks into latest-only / FIFO inboxes; images rate-limited).
"""

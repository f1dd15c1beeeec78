"""The console's settings (`[agents.<name>.settings]` of a console agent)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ConsoleConfig:
    # Spawn the native rerun viewer; without a display the console records instead and says so.
    viewer: bool = False
    # Serve rerun's web viewer (and the gRPC server it reads) on localhost.
    serve: bool = False
    # Write the run to this .rrd; "" records to <run_dir>/team.rrd unless a viewer or server is on.
    record_path: str = ""
    # The launcher's run directory (runs/<time>/); "" makes one under the team's runs_dir.
    run_dir: str = ""
    # A new file (team.1.rrd, team.2.rrd, ...) every this many seconds when the file is the
    # only sink: rerun's file sink holds what it wrote in memory until the file closes (the
    # default team's console grew 60-130 MB a minute in the hour's soak, peaks of 0.8-1.3 GB
    # with 300 s segments), and a closed segment is whole whatever happens later.
    # 0: one file for the run.
    record_segment_s: float = 120.0
    # Port of the spawned native viewer.
    viewer_port: int = 9876
    # Port of the gRPC server the web viewer reads from (--serve); not the viewer's, so both fit.
    grpc_port: int = 9877
    # Port of the web viewer's HTTP server (--serve).
    web_port: int = 9090
    # What the gRPC server keeps for viewers that connect late.
    server_memory_limit: str = "1GiB"
    # Camera images per second per camera at most: frames are big, the console must stay cheap.
    image_rate_hz: float = 5.0
    # JPEG quality of logged images; 0 logs them raw (larger files, no encoding cost).
    jpeg_quality: int = 75
    # Also log the depth images (at the image rate); off by default, they double the file size.
    log_depth: bool = False
    # How often the agents' status is asked for (a Zenoh query, off the logging loop).
    status_period_s: float = 1.0
    # The site map's camera: looks straight down at this floor point (world x, y), from this high.
    map_centre: tuple[float, float] = (2.0, 0.0)
    map_eye_height_m: float = 6.0
    # The working robot's footprint on the map (length, width, height), m: its state has no size.
    robot_size: tuple[float, float, float] = (0.6, 0.45, 0.5)
    # The local robot's footprint on the map (diameter, height), m.
    local_robot_size: tuple[float, float] = (0.35, 0.3)
    # Poses of the local robot kept as its trail on the map (one per map update).
    trail_length: int = 200
    # Map updates per second at most (robots, trail, wide objects, truth): their messages
    # come at 15-30 Hz and each costs rerun work nobody watching can see.
    map_rate_hz: float = 5.0
    # Candidate viewpoints drawn on the map, best first.
    max_candidates: int = 30

    def __post_init__(self) -> None:
        for name in ("viewer_port", "grpc_port", "web_port"):
            if not 1 <= getattr(self, name) <= 65535:
                raise ValueError(f"{name} must be within 1..65535")
        if not 0 < self.image_rate_hz <= 120:
            raise ValueError("image_rate_hz must be within (0, 120]")
        if not 0 < self.map_rate_hz <= 120:
            raise ValueError("map_rate_hz must be within (0, 120]")
        if not 0 <= self.jpeg_quality <= 100:
            raise ValueError("jpeg_quality must be within 0..100 (0 = raw)")
        if self.status_period_s <= 0:
            raise ValueError("status_period_s must be > 0")
        if self.record_segment_s < 0:
            raise ValueError("record_segment_s must be >= 0 (0: one file)")
        if self.map_eye_height_m <= 0:
            raise ValueError("map_eye_height_m must be > 0")
        if min(self.robot_size) <= 0 or min(self.local_robot_size) <= 0:
            raise ValueError("robot sizes must be > 0")
        if self.trail_length < 0 or self.max_candidates < 0:
            raise ValueError("trail_length and max_candidates must be >= 0")
        if self.record_path and not self.record_path.endswith(".rrd"):
            raise ValueError(f"record_path {self.record_path!r} must end in .rrd")

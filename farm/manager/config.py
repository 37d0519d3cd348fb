"""Settings of a farm server (the service and its store); workers get theirs on the
command line."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tessera.farm.store.db import sqlite_url

GiB = 1024**3


@dataclass
class FarmConfig:
    data_dir: Path
    db_url: str | None = None  # default: SQLite file in data_dir
    shared_roots: list[Path] = field(default_factory=list)  # stages and assets may live here
    # Bundles and job outputs (default: data_dir). Replicas of one farm (several services on
    # one PostgreSQL) name the same folder on shared storage here: any replica serves any
    # worker's download and upload, and the assembler reads what another replica stored.
    store_dir: Path | None = None
    lease_seconds: float = 30.0  # a worker silent this long loses its task
    heartbeat_interval: float = 5.0  # told to workers; well below lease_seconds
    offline_after: float = 60.0  # a worker silent this long is shown offline
    sweep_interval: float = 2.0
    event_retention: float = 7 * 24 * 3600.0  # seconds the SSE feed can be replayed
    max_upload_bytes: int = 2 * GiB
    max_bundle_bytes: int = 8 * GiB  # total uncompressed size of a zip bundle
    max_bundle_files: int = 20_000
    max_compression_ratio: float = 200.0  # per entry; zip bombs reach 1000x and more
    asset_check_timeout: float = 120.0
    # A submission is written this many task rows per transaction (farm/manager/submit.py).
    submit_batch_rows: int = 500
    # Bounded work (farm/manager/limits.py): a submission over any of these gets 422.
    max_tasks_per_job: int = 100_000
    max_queued_tasks: int = 1_000_000  # queued tasks over the whole farm, this job's included
    max_frames_per_job: int = 100_000
    max_resolution: int = 16_384  # pixels on either side of a resolution override
    max_samples: int = 65_536  # per pixel: the samples override, and the sum of a job's sample passes

    def __post_init__(self) -> None:
        self.data_dir = Path(self.data_dir).resolve()
        self.shared_roots = [Path(p).resolve() for p in self.shared_roots]
        self.store_dir = Path(self.store_dir).resolve() if self.store_dir is not None else None

    @property
    def database_url(self) -> str:
        return self.db_url or sqlite_url(self.data_dir / "tessera.db")

    @property
    def store_root(self) -> Path:
        return self.store_dir or self.data_dir

    @property
    def bundles_dir(self) -> Path:
        return self.store_root / "bundles"

    @property
    def jobs_dir(self) -> Path:
        return self.store_root / "jobs"

    def job_dir(self, job_id: str) -> Path:
        return self.jobs_dir / job_id

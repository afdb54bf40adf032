"""The service's settings: one typed object, from flags, ``COSTATE_*`` variables and a file.

Precedence, highest first: values passed to :class:`Settings` (the command-line
flags of ``costate serve``), environment variables (``COSTATE_PORT=9000``,
lists as JSON: ``COSTATE_API_KEYS='["alice=secret"]'``), the settings file
(TOML, YAML or JSON, named by ``COSTATE_SETTINGS_FILE`` or ``--settings``),
then the defaults below.
"""

from __future__ import annotations

import hashlib
import ipaddress
import json
import os
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator
from pydantic_settings import (BaseSettings, NoDecode, JsonConfigSettingsSource, PydanticBaseSettingsSource,
                               SettingsConfigDict, TomlConfigSettingsSource, YamlConfigSettingsSource)

LOOPBACK_NAMES = {"localhost", "ip6-localhost"}


def hash_key(key: str) -> str:
    """The stored form of an API key: sha256 hex of the key's UTF-8 bytes."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="COSTATE_", extra="forbid", validate_default=True)

    # --- where and how to listen
    host: str = Field("127.0.0.1", description="Address to bind. Anything but loopback needs API keys or insecure.")
    port: int = Field(8000, ge=0, le=65535)
    insecure: bool = Field(False, description="Allow binding a non-loopback address without API keys.")
    # NoDecode: a plain COSTATE_API_KEYS=alice=KEY,bob=KEY2 reaches the comma-splitting validator
    # (pydantic-settings would otherwise parse list variables as JSON and fail).
    api_keys: Annotated[list[str], NoDecode] = Field(
        [], description="API keys as 'TENANT=KEY' (or just 'KEY': the tenant is named after the key's hash). "
                        "Only their sha256 hashes are kept in memory.")
    api_key_hashes: Annotated[list[str], NoDecode] = Field(
        [], description="Pre-hashed keys as 'TENANT=SHA256HEX', for settings files that must not hold keys.")
    admin_keys: Annotated[list[str], NoDecode] = Field(
        [], description="Keys of operators (Prometheus, say) as 'NAME=KEY' or 'KEY': the only ones that may read "
                        "/metrics once any key is configured. Not tenants' keys: they reach no job.")
    admin_key_hashes: Annotated[list[str], NoDecode] = Field(
        [], description="Pre-hashed admin keys as 'NAME=SHA256HEX'.")
    api_keys_file: Path | None = Field(None, description="A file of API keys, one 'TENANT=KEY' (or 'KEY') a line "
                                                         "('#' comments): keys on a command line are readable by "
                                                         "every local user in ps.")
    admin_keys_file: Path | None = Field(None, description="A file of admin keys, one 'NAME=KEY' a line.")
    trusted_hosts: Annotated[list[str] | None, NoDecode] = Field(
        None, description="Host names the service answers to ('*.example.com' and '*' allowed); others get 400 "
                          "(DNS rebinding). Default: the loopback names when binding loopback, else any.")
    allowed_origins: Annotated[list[str], NoDecode] = Field(
        [], description="Origins (https://app.example.com) besides the service's own that may send POST and DELETE "
                        "requests; any other Origin is refused (403).")
    log_level: str = "info"

    # --- storage
    data_dir: Path = Field(Path("data"), description="Directory for the SQLite file and solver logs.")
    database: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///DATA_DIR/costate.sqlite.")

    # --- workers
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=0, le=256,
                         description="Worker processes (each runs one solve at a time); 0 runs none.")
    job_wall_time: float = Field(600.0, gt=0, le=86_400,
                                 description="Largest options.limits.wall_time a job may ask for [s].")
    kill_margin: float = Field(10.0, ge=0, description="Seconds past a job's wall time before its process is ended.")
    job_memory_mb: int = Field(4096, ge=0, description="Address-space limit of a solve process [MiB], 0: none.")
    solve_processes: int = Field(0, ge=0, le=256,
                                 description="Processes one solve may run at once (the search's starts, the MINLP's "
                                             "switching-time solves); 0: the cores divided among the workers.")
    term_grace: float = Field(1.0, ge=0, le=30, description="Seconds between SIGTERM and SIGKILL of a solve.")
    lease_seconds: float = Field(30.0, gt=1, description="A running job's lease; renewed by heartbeats.")
    heartbeat_seconds: float = Field(5.0, gt=0)
    reaper_seconds: float = Field(10.0, gt=0, description="How often orphaned jobs are looked for.")
    max_attempts: int = Field(3, ge=1, le=100, description="Runs of a job before an orphaned one is failed.")
    poll_seconds: float = Field(1.0, gt=0, description="Idle workers look for queued jobs this often.")
    shutdown_grace: float = Field(0.0, ge=0, description="On shutdown, seconds running solves get to finish "
                                                           "before they are ended and re-queued.")
    nlp_events_per_second: float = Field(5.0, gt=0, description="Throttle of NLP-iteration events per job.")
    live_document_seconds: float = Field(0.25, ge=0, description="While someone follows a job (an event stream, a "
                                         "read of its live document), its live document (the latest mesh's "
                                         "solution) is relayed to the store at most this often [s], the latest only.")
    unfollowed_document_seconds: float = Field(5.0, ge=0, description="The same while nobody follows the job (its "
                                               "first live document goes at once); NLP events nobody follows are "
                                               "kept at most once a second.")
    relay_unlistened: bool = Field(False, description="Relay live documents and every throttled progress event "
                                                      "even when nobody follows the job (as before issue 20).")
    max_log_bytes: int = Field(5_000_000, ge=1000, description="Solver log kept per job.")
    executor: str = Field("local", description="Where solves run: 'local' (the worker processes above) or "
                                                "'dask://HOST:PORT' (a Dask distributed scheduler).")
    fork_server: bool = Field(True, description="Fork solve processes from a per-worker process that has the "
                                                "solver loaded (fast); false: a fresh interpreter per solve.")
    shared_nlps: bool = Field(True, description="The fork server builds again, after a job, the models and NLPs "
                                                "the job built, so that later jobs of the same structure and tenant "
                                                "inherit them built (needs fork_server).")
    shared_nlp_max: int = Field(8, ge=1, le=256, description="Structures (model and its NLPs) a fork server holds "
                                                             "built; the least recently learned go first.")
    shared_nlp_memory_mb: int = Field(1024, ge=64, description="A fork server whose resident memory grows past "
                                                               "this [MiB] is replaced by a fresh one (its forks "
                                                               "count its memory in their address-space limit).")

    # --- limits of the API
    max_request_bytes: int = Field(4_000_000, ge=1000, description="Largest request body.")
    max_spec_bytes: int = Field(2_000_000, ge=100, description="Largest spec (as JSON).")
    submit_rate: float = Field(10.0, gt=0, description="Sustained job submissions per second per tenant.")
    submit_burst: int = Field(100, ge=1, description="Submissions a tenant may make at once.")
    max_sample_values: int = Field(1_000_000, ge=1000, description="Numbers one GET /jobs/{id}/solution?t=... may "
                                                                   "ask for: times x states and controls.")
    check_workers: int = Field(2, ge=0, le=64, description="Processes that check job and sweep requests (their "
                                                           "CPU stays out of the API's event loop); 0: in the API.")
    check_per_tenant: int = Field(1, ge=1, le=64, description="Checks of one tenant in the check processes at "
                                                              "once; its others wait their turn.")
    check_timeout: float = Field(10.0, gt=0, le=600, description="A request whose check takes longer is refused "
                                                                 "(422) and its check ended [s].")
    key_failure_rate: float = Field(1.0, gt=0, description="Unknown API keys a client address may present per "
                                                           "second, sustained; past the burst it gets 429.")
    key_failure_burst: int = Field(20, ge=1, description="Unknown API keys a client address may present at once.")
    sse_poll_seconds: float = Field(0.2, gt=0, description="How often a job's one event poller reads the store "
                                                           "(however many streams follow the job).")
    sse_max_streams: int = Field(100, ge=1, description="Open event streams per tenant; 429 beyond.")
    sse_keepalive_seconds: float = Field(15.0, gt=0)
    http_shutdown_seconds: float = Field(3.0, ge=0, description="Open connections get this long on shutdown.")

    store_check_seconds: float = Field(5.0, gt=0, description="How often the API checks that the store takes "
                                                               "writes.")
    store_fail_exit_seconds: float = Field(60.0, ge=0, description="After the store has not taken writes for this "
                                                                   "long the service logs it and exits with status "
                                                                   "3, for its supervisor to restart it; 0: never.")

    # --- what is kept, and for how long
    storage_quota_mb: float = Field(2048.0, ge=0, description="What one tenant's jobs may hold in the store "
                                                              "(specs, documents, logs, events) [MB]; a "
                                                              "submission past it gets 507. 0: no quota.")
    retention_days: float = Field(0.0, ge=0, description="Finished jobs and sweeps are deleted this long after "
                                                         "they ended [days]; 0 keeps them until DELETE.")
    retention_check_seconds: float = Field(60.0, gt=0, description="How often expired jobs are looked for.")

    settings_file: Path | None = Field(None, description="TOML, YAML or JSON file with any of these settings.")

    @classmethod
    def settings_customise_sources(cls, settings_cls: type[BaseSettings], init_settings: PydanticBaseSettingsSource,
                                   env_settings: PydanticBaseSettingsSource,
                                   dotenv_settings: PydanticBaseSettingsSource,
                                   file_secret_settings: PydanticBaseSettingsSource):
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        file = init_settings.init_kwargs.get("settings_file") or os.environ.get("COSTATE_SETTINGS_FILE")
        if file:
            path = Path(file)
            if not path.exists():
                raise FileNotFoundError(f"settings file {path} does not exist")
            suffix = path.suffix.lower()
            if suffix == ".toml":
                sources.append(TomlConfigSettingsSource(settings_cls, toml_file=path))
            elif suffix in (".yaml", ".yml"):
                sources.append(YamlConfigSettingsSource(settings_cls, yaml_file=path))
            elif suffix == ".json":
                sources.append(JsonConfigSettingsSource(settings_cls, json_file=path))
            else:
                raise ValueError(f"settings file {path}: use .toml, .yaml or .json")
        return tuple(sources)

    @field_validator("api_keys", "api_key_hashes", "admin_keys", "admin_key_hashes", "trusted_hosts",
                     "allowed_origins", mode="before")
    @classmethod
    def _split(cls, v: Any) -> Any:
        """A JSON list, or comma-separated text (``alice=KEY1,bob=KEY2``)."""
        if isinstance(v, str):
            if v.lstrip().startswith("["):
                return json.loads(v)
            return [s for s in (p.strip() for p in v.split(",")) if s]
        return v

    @field_validator("executor")
    @classmethod
    def _check_executor(cls, v: str) -> str:
        if v != "local" and not (v.startswith("dask://") and len(v) > len("dask://")):
            raise ValueError("executor is 'local' or 'dask://HOST:PORT'")
        return v

    @model_validator(mode="after")
    def _check_keys(self) -> "Settings":
        if self.api_keys_file is not None:
            self.api_keys = [*self.api_keys, *read_key_file(self.api_keys_file)]
        if self.admin_keys_file is not None:
            self.admin_keys = [*self.admin_keys, *read_key_file(self.admin_keys_file)]
        self.key_table()  # raises for malformed entries
        self.admin_key_table()
        return self

    # ---------------------------------------------------------------- derived
    @property
    def database_url(self) -> str:
        if self.database:
            return self.database
        return f"sqlite:///{(self.data_dir / 'costate.sqlite').resolve()}"

    def solve_process_share(self) -> int:
        """Processes one solve may run at once: ``solve_processes``, or the cores divided among the workers."""
        if self.solve_processes:
            return self.solve_processes
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # not on Linux
            cores = os.cpu_count() or 1
        return max(1, cores // max(1, self.workers))

    @property
    def log_dir(self) -> Path:
        return self.data_dir / "logs"

    def key_table(self) -> dict[str, str]:
        """sha256 hex of each API key -> its tenant."""
        return _table(self.api_keys, self.api_key_hashes, "api_key_hashes")

    def admin_key_table(self) -> dict[str, str]:
        """sha256 hex of each admin key -> its name."""
        table = _table(self.admin_keys, self.admin_key_hashes, "admin_key_hashes")
        shared = set(table) & set(self.key_table())
        if shared:
            raise ValueError("a key is both an API key and an admin key: give operators keys of their own")
        return table

    @property
    def trusted_host_names(self) -> list[str]:
        if self.trusted_hosts is not None:
            return list(self.trusted_hosts)
        if self.is_loopback():
            return sorted({"localhost", "127.0.0.1", "[::1]", "::1", "ip6-localhost", self.host.lower()})
        return ["*"]

    @property
    def auth_enabled(self) -> bool:
        return bool(self.api_keys or self.api_key_hashes)

    @property
    def metrics_open(self) -> bool:
        """/metrics answers without a key only when the service has no keys at all."""
        return not (self.auth_enabled or self.admin_keys or self.admin_key_hashes)

    def is_loopback(self) -> bool:
        if self.host in LOOPBACK_NAMES:
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    def check_exposure(self) -> None:
        """Refuse to serve a non-loopback address without keys, unless insecure is set."""
        if not self.is_loopback() and not self.auth_enabled and not self.insecure:
            raise PermissionError(
                f"refusing to bind {self.host}: that address is reachable from other machines and no API keys "
                "are configured. Give --api-key TENANT=KEY (or COSTATE_API_KEYS), or --insecure to serve "
                "without authentication.")


def read_key_file(path: Path) -> list[str]:
    """The entries of a key file: one a line, blank lines and '#' comments skipped."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"key file {path}: {err.strerror or err}") from None
    return [line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def _table(keys: list[str], hashes: list[str], hashes_name: str) -> dict[str, str]:
    """sha256 hex -> name, from 'NAME=KEY' (or 'KEY': named after its hash) and 'NAME=SHA256HEX' entries."""
    table: dict[str, str] = {}
    for entry in keys:
        name, sep, key = entry.partition("=")
        if not sep:
            name, key = "", entry
        if len(key) < 8:
            raise ValueError("an API key must have at least 8 characters")
        digest = hash_key(key)
        table[digest] = name or f"key-{digest[:8]}"
    for entry in hashes:
        name, sep, digest = entry.partition("=")
        digest = digest.lower()
        if not sep or not name or len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise ValueError(f"{hashes_name} entries look like NAME=<64 hex digits>")
        table[digest] = name
    return table

"""CurveZMQ key files and the allowlist they form (docs/SECURITY.md).

A key pair is two files in ZeroMQ's certificate format, readable by ``zmq.auth``:
``NAME.key`` (public, safe to copy to every machine) and ``NAME.key_secret``
(secret, mode 0600, stays on its owner's machine). Their metadata says what the key
may do: a *member* key names the one endpoint its member binds, a *client* key has no
endpoint and serves operators' CLI calls. Binding a member key to its endpoint is what
lets a member find the server key of a seed peer before any message, and what lets a
receiver check that a peer message claiming endpoint E really comes from E's key.

The allowlist of a key directory is every ``*.key`` in it. ``KeyRing.load`` reads it
whole; the daemon reloads it when the directory changes (or on SIGHUP), so adding or
revoking a key needs no restart.
"""

from __future__ import annotations

import datetime
import os
import re
from dataclasses import dataclass
from pathlib import Path

import zmq
import zmq.auth

MEMBER = "member"
CLIENT = "client"
ROLES = (MEMBER, CLIENT)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_METADATA_LINE = re.compile(r'^\s+([A-Za-z0-9_-]+)\s*=\s*"(.*)"\s*$')


class KeyFileError(ValueError):
    """A key directory or key file that cannot be used; the message names the file."""


@dataclass(frozen=True)
class PublicKey:
    name: str
    public: bytes  # Z85, 40 bytes
    role: str
    endpoint: str | None
    path: Path


@dataclass(frozen=True)
class KeyRing:
    """The allowlist of a key directory, indexed the two ways the daemon looks keys up."""

    directory: Path
    keys: tuple[PublicKey, ...]

    @classmethod
    def load(cls, directory: str | os.PathLike) -> KeyRing:
        folder = Path(directory)
        if not folder.is_dir():
            raise KeyFileError(f"{folder}: no such key directory (make one with leader-elect keys generate)")
        keys = tuple(read_public(path) for path in sorted(folder.glob("*.key")))
        seen: dict[str, Path] = {}
        for key in keys:
            if key.endpoint is not None:
                if key.endpoint in seen:
                    raise KeyFileError(f"{key.path}: endpoint {key.endpoint} is already the endpoint of "
                                    f"{seen[key.endpoint]}; one member key per endpoint")
                seen[key.endpoint] = key.path
        return cls(folder, keys)

    def by_public(self, public: bytes) -> PublicKey | None:
        return self._by_public.get(public)

    def for_endpoint(self, endpoint: str) -> PublicKey | None:
        return self._by_endpoint.get(endpoint)

    def by_name(self, name: str) -> PublicKey | None:
        return next((k for k in self.keys if k.name == name), None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_public", {k.public: k for k in self.keys})
        object.__setattr__(self, "_by_endpoint", {k.endpoint: k for k in self.keys if k.endpoint is not None})


def directory_signature(directory: str | os.PathLike) -> tuple[tuple[str, int, int], ...]:
    """What changes when a key file is added, removed or rewritten: the cue to reload."""
    entries = []
    for path in sorted(Path(directory).glob("*.key")):
        try:
            stat = path.stat()
        except FileNotFoundError:
            continue
        entries.append((path.name, stat.st_mtime_ns, stat.st_size))
    return tuple(entries)


def read_metadata(path: Path) -> dict[str, str]:
    metadata: dict[str, str] = {}
    in_metadata = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not line[0].isspace():
            in_metadata = line.strip() == "metadata"
            continue
        match = _METADATA_LINE.match(line)
        if in_metadata and match:
            metadata[match.group(1)] = match.group(2)
    return metadata


def read_public(path: Path) -> PublicKey:
    try:
        public, _ = zmq.auth.load_certificate(str(path))
        metadata = read_metadata(path)
    except (OSError, ValueError, UnicodeDecodeError) as error:
        raise KeyFileError(f"{path}: not a readable public key: {error}") from None
    if public is None or len(public) != 40:
        raise KeyFileError(f"{path}: no 40-character Z85 public-key")
    role = metadata.get("role", CLIENT)
    if role not in ROLES:
        raise KeyFileError(f"{path}: role {role!r} is not one of {', '.join(ROLES)}")
    endpoint = metadata.get("endpoint") or None
    if role == MEMBER and endpoint is None:
        raise KeyFileError(f"{path}: a member key must name its endpoint")
    return PublicKey(path.name.removesuffix(".key"), public, role, endpoint, path)


def read_secret(path: Path) -> tuple[bytes, bytes]:
    """(public, secret) of a ``.key_secret`` file."""
    try:
        public, secret = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError, UnicodeDecodeError) as error:
        raise KeyFileError(f"{path}: not a readable secret key: {error}") from None
    if secret is None or public is None:
        raise KeyFileError(f"{path}: holds no secret-key")
    return public, secret


def own_member_key(directory: str | os.PathLike, endpoint: str) -> tuple[bytes, bytes]:
    """The secret key in ``directory`` whose member certificate names ``endpoint``."""
    folder = Path(directory)
    for path in sorted(folder.glob("*.key_secret")):
        if read_metadata(path).get("endpoint") == endpoint:
            return read_secret(path)
    raise KeyFileError(f"{folder}: no secret key for endpoint {endpoint} (generate one with "
                    f"leader-elect keys generate {folder} --name NAME --endpoint {endpoint})")


def client_key(directory: str | os.PathLike, name: str | None) -> tuple[bytes, bytes]:
    """The operator's secret key: ``NAME.key_secret``, or the only client key in the directory."""
    folder = Path(directory)
    if name is not None:
        return read_secret(folder / f"{name}.key_secret")
    candidates = [p for p in sorted(folder.glob("*.key_secret")) if read_metadata(p).get("role", CLIENT) == CLIENT]
    if len(candidates) != 1:
        raise KeyFileError(f"{folder}: {len(candidates)} client secret keys; name one with --key-name")
    return read_secret(candidates[0])


def generate(directory: str | os.PathLike, name: str, endpoint: str | None = None) -> tuple[Path, Path]:
    """Write NAME.key and NAME.key_secret (0600); a member key when ``endpoint`` is given."""
    if not _NAME.match(name):
        raise KeyFileError(f"key name {name!r} may hold only letters, digits, '-', '_' and '.' (at most 64)")
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    public_path, secret_path = folder / f"{name}.key", folder / f"{name}.key_secret"
    for path in (public_path, secret_path):
        if path.exists():
            raise KeyFileError(f"{path}: exists; refusing to overwrite a key")
    metadata = {"role": MEMBER if endpoint else CLIENT, "name": name}
    if endpoint:
        metadata["endpoint"] = endpoint
    public, secret = zmq.curve_keypair()
    banner = f"#   ****  Generated on {datetime.datetime.now():%Y-%m-%d %H:%M:%S} by leader-elect keys generate  ****\n"
    _write(public_path, banner + "#   ZeroMQ CURVE Public Certificate\n", metadata, public, None, 0o644)
    secret_banner = banner + "#   ZeroMQ CURVE **Secret** Certificate\n#   DO NOT PROVIDE THIS FILE TO OTHER USERS\n"
    _write(secret_path, secret_banner, metadata, public, secret, 0o600)
    return public_path, secret_path


def _write(path: Path, banner: str, metadata: dict[str, str], public: bytes, secret: bytes | None, mode: int) -> None:
    lines = [banner.rstrip("\n"), "", "metadata"]
    lines += [f'    {key} = "{value}"' for key, value in metadata.items()]
    lines += ["curve", f'    public-key = "{public.decode()}"']
    if secret is not None:
        lines.append(f'    secret-key = "{secret.decode()}"')
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")


@dataclass(frozen=True)
class ClientKeys:
    """What a CLI call needs to reach one member over CURVE."""

    public: bytes
    secret: bytes
    server: bytes


def keys_for_client(directory: str | os.PathLike, endpoint: str, name: str | None) -> ClientKeys:
    """The operator's own key pair and the server key of the member at ``endpoint``."""
    public, secret = client_key(directory, name)
    member = KeyRing.load(directory).for_endpoint(endpoint)
    if member is None:
        raise KeyFileError(f"{directory}: no member key names endpoint {endpoint}, so its server key is unknown")
    return ClientKeys(public, secret, member.public)

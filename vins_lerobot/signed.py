"""Files a library can only read back by unpickling (Stable-Baselines3's model.zip and replay buffer), signed by the
run that wrote them and checked before they are read, so a results folder copied from elsewhere or changed runs
no code.

The signature is an HMAC-SHA256 of each file under a key of this machine's user (created on first use, readable by
that user only, outside any results folder): a folder planted or edited by someone else does not carry it.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from pathlib import Path

MANIFEST = "signatures.json"
KEY_ENV = "VINS_LEROBOT_KEY"  # the key file's path, where the default (under ~/.cache) is not wanted


class UnsignedFile(ValueError):
    """A file that would be unpickled does not carry this machine's signature: it is not read."""


def key_path() -> Path:
    return Path(os.environ.get(KEY_ENV) or Path.home() / ".cache" / "vins_lerobot" / "signing.key")


def signing_key() -> bytes:
    """This user's key, made once (32 random bytes, mode 0600; a rename, so two runs starting together agree)."""
    path = key_path()
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.{os.getpid()}")
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(secrets.token_bytes(32))
        try:
            os.link(partial, path)  # never replaces a key another run made first
        except FileExistsError:
            pass
        finally:
            partial.unlink()
    return path.read_bytes()


def digest(path: Path, key: bytes) -> str:
    mac = hmac.new(key, digestmod=hashlib.sha256)
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            mac.update(block)
    return mac.hexdigest()


def sign(folder: Path, names: list[str]) -> None:
    """Write the folder's manifest: each named file's signature."""
    key = signing_key()
    (Path(folder) / MANIFEST).write_text(json.dumps({n: digest(Path(folder) / n, key) for n in names}, indent=1))


def check_signed(folder: Path, names: list[str]) -> None:
    """Every named file must match the signature this machine's runs wrote, before anything reads it."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        manifest = {}
    key = signing_key()
    for name in names:
        expected = manifest.get(name) if isinstance(manifest, dict) else None
        if (not isinstance(expected, str) or not (folder / name).is_file()
                or not hmac.compare_digest(expected, digest(folder / name, key))):
            raise UnsignedFile(f"{folder / name} does not carry the signature this machine's runs write (a folder"
                               " from elsewhere, or changed since), so it was not read (reading it would unpickle"
                               f" it): delete {folder} to start that job over")

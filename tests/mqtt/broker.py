"""A real Mosquitto 2.0 broker for the MQTT tests, configured and run by the test itself.

Why a real broker and not a mock: the MAVLink<->MQTT bridge relies on what a deployed broker enforces —
username/password authentication, per-user topic ACLs (which Mosquitto applies silently: a denied publish
is acknowledged and dropped, a denied subscription delivers nothing), TLS with a private CA, and persistent
(clean_session=False) sessions whose queued QoS 1 messages survive a broker restart. A mock would only
show what its author believed the broker does.

Each `Mosquitto` writes everything it needs into one directory (normally pytest's tmp_path): its
configuration, a password file, an ACL file, a test CA with a server certificate valid for 127.0.0.1 and
localhost, an unrelated "other" CA (to show that verification really happens), a client certificate, the
persistence database and the log. It listens on ephemeral ports on 127.0.0.1 only, so tests never depend on
(or collide with) a system broker on 1883, and several brokers can run at once.

Install the broker with `bash tools/bootstrap_mosquitto.sh` (tools/test.sh does it).
"""

from __future__ import annotations

import base64
import hashlib
import os
import pwd
import secrets
import shutil
import signal
import socket
import struct
import subprocess
import time
from pathlib import Path
from types import TracebackType
from typing import Final

BRIDGE_USER: Final = "bridge"
OPERATOR_USER: Final = "operator"
GUEST_USER: Final = "guest"
USERS: Final = (BRIDGE_USER, OPERATOR_USER, GUEST_USER)

# What each user may do, as (access, topic pattern) lines of Mosquitto's acl_file. These are the rules the
# bridge tests rely on: the bridge owns the mavlink/ tree (other/# lets tests show it is not limited to it),
# an operator reads everything and may only send commands and raw MAVLink to vehicles, a guest sees only
# the status summaries and the manifest.
ACL: Final[dict[str, tuple[tuple[str, str], ...]]] = {
    BRIDGE_USER: (("readwrite", "mavlink/#"), ("readwrite", "other/#")),
    OPERATOR_USER: (
        ("read", "mavlink/#"),
        ("write", "mavlink/+/command/#"),
        ("write", "mavlink/+/mavlink/to_vehicle"),
    ),
    GUEST_USER: (("read", "mavlink/+/status"), ("read", "mavlink/manifest")),
}

INSTALL_HINT: Final = "run `bash tools/bootstrap_mosquitto.sh` (it installs Debian's mosquitto package)"

# Debian installs the broker in /usr/sbin, which is not on every user's PATH.
_SBIN_DIRS: Final = ("/usr/sbin", "/usr/local/sbin")
# Mosquitto 2.0's own password hash ("sha512-pbkdf2", `$7$`): the iteration count and salt size that
# mosquitto_passwd 2.0 writes.
_PBKDF2_ITERATIONS: Final = 101
_SALT_BYTES: Final = 12


class MosquittoNotInstalledError(RuntimeError):
    """The mosquitto broker (or openssl) is missing: the MQTT tests need the real thing, not a skip."""


class MosquittoError(RuntimeError):
    """The broker did not start or stop as asked; the message carries its log."""


def find_executable(name: str) -> str | None:
    """Return the path of `name` on PATH or in the sbin directories Debian puts daemons in."""
    found = shutil.which(name)
    if found is not None:
        return found
    for directory in _SBIN_DIRS:
        candidate = Path(directory) / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return None


def free_port(host: str = "127.0.0.1") -> int:
    """Return a TCP port that was free a moment ago (bound to port 0, then closed).

    There is a small race (another process may take it before the broker binds it); the kernel hands out
    ephemeral ports in rotation, so in practice the broker gets it. Picking the port ourselves, rather than
    letting the broker choose, is what lets `restart()` come back on the same ports.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        port: int = sock.getsockname()[1]
        return port


def hash_password(password: str, salt: bytes | None = None) -> str:
    """Return `password` hashed the way mosquitto_passwd 2.0 does (`$7$` = PBKDF2-HMAC-SHA512).

    Used when mosquitto_passwd is not installed (Debian's mosquitto package ships it, other installs may
    not), so the fixture does not depend on the tool; a test checks the broker accepts these hashes.
    """
    salt = secrets.token_bytes(_SALT_BYTES) if salt is None else salt
    digest = hashlib.pbkdf2_hmac("sha512", password.encode(), salt, _PBKDF2_ITERATIONS)
    return f"$7${_PBKDF2_ITERATIONS}${base64.b64encode(salt).decode()}${base64.b64encode(digest).decode()}"


def _mqtt_string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("!H", len(data)) + data


def _remaining_length(length: int) -> bytes:
    out = bytearray()
    while True:
        byte, length = length % 128, length // 128
        out.append(byte | (0x80 if length else 0))
        if not length:
            return bytes(out)


def mqtt_connect_code(host: str, port: int, username: str, password: str, timeout: float = 2.0) -> int:
    """Send one MQTT 3.1.1 CONNECT with credentials and return the CONNACK return code (0 = accepted).

    Readiness is "the broker authenticates a client", not merely "the port is open": a listener is bound
    before the password file is known good, so an accepted connection is the condition tests depend on.
    Raises OSError while the broker is not listening yet.
    """
    client_id = f"fixture-probe-{secrets.token_hex(4)}"
    flags = 0x80 | 0x40 | 0x02  # username, password, clean session
    variable = _mqtt_string("MQTT") + bytes([4, flags]) + struct.pack("!H", 10)
    payload = _mqtt_string(client_id) + _mqtt_string(username) + _mqtt_string(password)
    body = variable + payload
    packet = bytes([0x10]) + _remaining_length(len(body)) + body
    with socket.create_connection((host, port), timeout=timeout) as sock:
        sock.sendall(packet)
        connack = b""
        while len(connack) < 4:
            chunk = sock.recv(4 - len(connack))
            if not chunk:
                msg = "connection closed before CONNACK"
                raise ConnectionError(msg)
            connack += chunk
        if connack[0] != 0x20:
            msg = f"expected CONNACK, got packet type {connack[0]:#x}"
            raise ConnectionError(msg)
        if connack[3] == 0:
            sock.sendall(b"\xe0\x00")  # DISCONNECT, so the broker logs a clean exit, not a socket error
        return connack[3]


class Mosquitto:
    """One Mosquitto broker process with its own configuration, users, ACL, test CA and persistence.

    Construct it with a directory it owns, then `start()`; `stop()` (SIGTERM: Mosquitto saves its
    persistence database), `kill()` (SIGKILL: nothing saved, like a crash) and `restart()` (same ports,
    same passwords, same database) let tests exercise reconnection and persistent sessions.
    """

    BRIDGE: Final = BRIDGE_USER
    OPERATOR: Final = OPERATOR_USER
    GUEST: Final = GUEST_USER
    USERS: Final = USERS

    def __init__(
        self,
        directory: Path | str,
        *,
        host: str = "127.0.0.1",
        use_mosquitto_passwd: bool = True,
        start_timeout: float = 15.0,
        stop_timeout: float = 10.0,
        log_all: bool = True,
    ) -> None:
        """Prepare (but do not start) a broker whose files all live in `directory`.

        Generates the passwords, the certificates and the configuration now, so that their paths and the
        ports are known before `start()` (tests can build clients first) and stay the same across restarts.
        `use_mosquitto_passwd=False` writes the password file in Python instead of with mosquitto_passwd.
        Raises MosquittoNotInstalledError when mosquitto or openssl is missing.
        """
        mosquitto = find_executable("mosquitto")
        openssl = find_executable("openssl")
        if mosquitto is None or openssl is None:
            missing = " and ".join(
                n for n, p in (("mosquitto", mosquitto), ("openssl", openssl)) if p is None
            )
            msg = f"{missing} not found (looked on PATH and in {', '.join(_SBIN_DIRS)}): {INSTALL_HINT}"
            raise MosquittoNotInstalledError(msg)
        self._mosquitto: str = mosquitto
        self._openssl: str = openssl
        self._passwd_tool: str | None = find_executable("mosquitto_passwd") if use_mosquitto_passwd else None
        self.directory: Path = Path(directory).resolve()  # absolute: tools run with cwd=directory
        self.directory.mkdir(parents=True, exist_ok=True)
        self._host = host
        self._port = free_port(host)
        self._tls_port = free_port(host)
        while self._tls_port == self._port:
            self._tls_port = free_port(host)
        self._log_types = (
            "all" if log_all else "error\nlog_type warning\nlog_type notice"
        )  # benchmarks: quiet
        self._start_timeout = start_timeout
        self._stop_timeout = stop_timeout
        self._passwords: dict[str, str] = {user: secrets.token_urlsafe(16) for user in USERS}
        self._process: subprocess.Popen[bytes] | None = None
        self._tls_dir = self.directory / "tls"
        self._persistence_dir = self.directory / "persistence"
        self._log_file = self.directory / "mosquitto.log"
        self._output_file = self.directory / "mosquitto.out"  # stdout/stderr: errors before the log opens
        self.config_file: Path = self.directory / "mosquitto.conf"
        self.password_file: Path = self.directory / "passwords"
        self.acl_file: Path = self.directory / "acl"
        self._make_certificates()
        self._write_password_file()
        self._write_acl_file()
        self._write_config()

    # --- what tests connect to ----------------------------------------------------------------------------

    @property
    def host(self) -> str:
        """The address both listeners are bound to (127.0.0.1: never reachable from outside the machine)."""
        return self._host

    @property
    def port(self) -> int:
        """The plain MQTT listener's port."""
        return self._port

    @property
    def tls_port(self) -> int:
        """The MQTT-over-TLS listener's port (server certificate signed by `ca_file`)."""
        return self._tls_port

    @property
    def url(self) -> str:
        """`mqtt://host:port`, for code that takes a broker URL."""
        return f"mqtt://{self._host}:{self._port}"

    @property
    def tls_url(self) -> str:
        """`mqtts://host:tls_port`, for code that takes a broker URL."""
        return f"mqtts://{self._host}:{self._tls_port}"

    @property
    def ca_file(self) -> Path:
        """The test CA's certificate: the one that verifies the broker's server certificate."""
        return self._tls_dir / "ca.crt"

    @property
    def other_ca_file(self) -> Path:
        """An unrelated CA's certificate: verifying the broker with it must fail."""
        return self._tls_dir / "other-ca.crt"

    @property
    def server_cert(self) -> Path:
        """The broker's certificate (subjectAltName IP:127.0.0.1 and DNS:localhost)."""
        return self._tls_dir / "server.crt"

    @property
    def client_cert(self) -> Path:
        """A client certificate signed by the test CA (CN=bridge); the broker accepts, not requires, it."""
        return self._tls_dir / "client.crt"

    @property
    def client_key(self) -> Path:
        """The private key of `client_cert` (unencrypted PEM)."""
        return self._tls_dir / "client.key"

    @property
    def passwords(self) -> dict[str, str]:
        """User name -> password (random for each instance, the same across restarts). A copy."""
        return dict(self._passwords)

    def password(self, user: str) -> str:
        """The password of `user` (one of USERS)."""
        return self._passwords[user]

    def credentials(self, user: str) -> tuple[str, str]:
        """(username, password) of `user`, for `aiomqtt.Client(..., username=u, password=p)`."""
        return user, self._passwords[user]

    @property
    def pid(self) -> int | None:
        """The broker's process id while it runs, else None."""
        return self._process.pid if self.running and self._process is not None else None

    @property
    def running(self) -> bool:
        """Whether the broker process is alive."""
        return self._process is not None and self._process.poll() is None

    @property
    def log_file(self) -> Path:
        """Mosquitto's log (`log_type all`), appended to across restarts."""
        return self._log_file

    def log_text(self) -> str:
        """Mosquitto's log so far ('' before the first start)."""
        return self._log_file.read_text(errors="replace") if self._log_file.exists() else ""

    # --- lifecycle --------------------------------------------------------------------------------------

    def start(self) -> None:
        """Spawn the broker and return once it authenticates a client on the plain port.

        Polls (no fixed sleep) until a CONNECT with the bridge's credentials is accepted, the process dies,
        or `start_timeout` passes; on failure raises MosquittoError with the broker's output and log.
        """
        if self.running:
            msg = "the broker is already running"
            raise MosquittoError(msg)
        with self._output_file.open("ab") as output:
            self._process = subprocess.Popen(
                [self._mosquitto, "-c", str(self.config_file)],
                stdin=subprocess.DEVNULL,
                stdout=output,
                stderr=subprocess.STDOUT,
                cwd=self.directory,
            )
        deadline = time.monotonic() + self._start_timeout
        last_error = "no attempt made"
        delay = 0.01
        while True:
            if self._process.poll() is not None:
                self._fail(f"mosquitto exited with code {self._process.returncode} while starting")
            try:
                code = mqtt_connect_code(self._host, self._port, *self.credentials(BRIDGE_USER))
            except OSError as exc:
                last_error = repr(exc)
            else:
                if code == 0:
                    return
                last_error = f"CONNACK return code {code}"
            if time.monotonic() >= deadline:
                self._terminate()
                self._fail(f"mosquitto did not accept a connection in {self._start_timeout} s ({last_error})")
            time.sleep(delay)
            delay = min(delay * 2, 0.2)

    def stop(self) -> None:
        """SIGTERM the broker (it saves its persistence database) and wait; SIGKILL it after `stop_timeout`.

        Does nothing if it is not running. Raises MosquittoError if it had to be killed, since then the
        database was not saved and a test relying on persistence would fail for a misleading reason.
        """
        if not self.running:
            return
        if not self._terminate():
            self._fail(f"mosquitto ignored SIGTERM for {self._stop_timeout} s and was killed")

    def kill(self) -> None:
        """SIGKILL the broker, like a crash: whatever it had not saved to its database is lost."""
        if self._process is None or self._process.poll() is not None:
            return
        self._process.send_signal(signal.SIGKILL)
        self._process.wait()

    def restart(self) -> None:
        """Stop (SIGTERM, database saved) then start again on the same ports with the same users."""
        self.stop()
        self.start()

    def __enter__(self) -> Mosquitto:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()

    def _terminate(self) -> bool:
        """SIGTERM and wait; SIGKILL on timeout. Return whether it exited on SIGTERM."""
        process = self._process
        if process is None or process.poll() is not None:
            return True
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=self._stop_timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            return False
        return True

    def _fail(self, reason: str) -> None:
        output = self._output_file.read_text(errors="replace") if self._output_file.exists() else ""
        msg = (
            f"{reason}\n--- config {self.config_file}\n{self.config_file.read_text()}"
            f"--- output {self._output_file}\n{output}--- log {self._log_file}\n{self.log_text()}"
        )
        raise MosquittoError(msg)

    # --- files --------------------------------------------------------------------------------------------

    def _run(self, *args: str) -> None:
        """Run a tool (openssl, mosquitto_passwd) and raise with its output if it fails."""
        result = subprocess.run(args, capture_output=True, text=True, check=False, cwd=self.directory)
        if result.returncode != 0:
            msg = f"{' '.join(args)} failed ({result.returncode}):\n{result.stdout}{result.stderr}"
            raise MosquittoError(msg)

    def _make_ca(self, name: str, common_name: str) -> None:
        """A self-signed CA with an EC P-256 key (fast to generate, unlike RSA, under a loaded CI machine)."""
        d = self._tls_dir
        self._run(
            self._openssl, "req", "-x509", "-new",
            "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", str(d / f"{name}.key"), "-out", str(d / f"{name}.crt"), "-days", "7",
            "-subj", f"/CN={common_name}",
            "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign",
            "-addext", "subjectKeyIdentifier=hash",
        )  # fmt: skip

    def _make_leaf(self, name: str, common_name: str, extensions: str) -> None:
        """A key and a certificate signed by the test CA, with the given X.509v3 extensions."""
        d = self._tls_dir
        ext_file = d / f"{name}.ext"
        ext_file.write_text(
            "basicConstraints=critical,CA:FALSE\n"
            "subjectKeyIdentifier=hash\n"
            "authorityKeyIdentifier=keyid,issuer\n" + extensions
        )
        self._run(
            self._openssl, "req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", str(d / f"{name}.key"), "-out", str(d / f"{name}.csr"),
            "-subj", f"/CN={common_name}",
        )  # fmt: skip
        self._run(
            self._openssl, "x509", "-req", "-in", str(d / f"{name}.csr"), "-CA", str(d / "ca.crt"),
            "-CAkey", str(d / "ca.key"), "-set_serial", str(secrets.randbits(63)), "-days", "7",
            "-out", str(d / f"{name}.crt"), "-extfile", str(ext_file),
        )  # fmt: skip

    def _make_certificates(self) -> None:
        """The test CA, the broker's certificate (127.0.0.1, localhost), a client certificate, another CA."""
        self._tls_dir.mkdir(exist_ok=True)
        self._make_ca("ca", "pyquad MQTT test CA")
        self._make_ca("other-ca", "pyquad unrelated CA")
        self._make_leaf(
            "server",
            "localhost",
            "keyUsage=critical,digitalSignature,keyEncipherment\n"
            "extendedKeyUsage=serverAuth\n"
            "subjectAltName=IP:127.0.0.1,DNS:localhost\n",
        )
        self._make_leaf(
            "client",
            BRIDGE_USER,
            "keyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=clientAuth\n",
        )

    def _write_password_file(self) -> None:
        """Hashed passwords, with mosquitto_passwd -b when it is installed, else in its `$7$` format."""
        self.password_file.unlink(missing_ok=True)
        if self._passwd_tool is not None:
            for index, user in enumerate(USERS):
                create = ("-c",) if index == 0 else ()
                self._run(
                    self._passwd_tool, *create, "-b", str(self.password_file), user, self._passwords[user]
                )
        else:
            lines = "".join(f"{user}:{hash_password(self._passwords[user])}\n" for user in USERS)
            self.password_file.write_text(lines)
        # Mosquitto 2.0.16 and later warn about (and later versions refuse) a password file others can read.
        self.password_file.chmod(0o600)

    def _write_acl_file(self) -> None:
        blocks = []
        for user, rules in ACL.items():
            lines = [f"user {user}"] + [f"topic {access} {pattern}" for access, pattern in rules]
            blocks.append("\n".join(lines) + "\n")
        self.acl_file.write_text("\n".join(blocks))
        self.acl_file.chmod(0o600)

    def _write_config(self) -> None:
        """mosquitto.conf: two listeners sharing one set of users and ACLs, persistence, a log file."""
        self._persistence_dir.mkdir(exist_ok=True)
        # Started as root, Mosquitto 2.0 drops to the user `mosquitto`, which cannot write pytest's tmp_path
        # (mode 0700, owned by root): stay the user we are. `user` is ignored when not started as root.
        user = pwd.getpwuid(os.geteuid()).pw_name
        d = self._tls_dir
        config = f"""\
# Written by tests/mqtt/broker.py for one test; see its docstring.
user {user}
per_listener_settings false
allow_anonymous false
password_file {self.password_file}
acl_file {self.acl_file}

persistence true
persistence_location {self._persistence_dir}/
persistence_file mosquitto.db
max_queued_messages 10000

log_dest file {self._log_file}
log_type {self._log_types}
connection_messages true
# small messages go out at once (no Nagle delay waiting for the peer's ACK): telemetry latency
set_tcp_nodelay true
log_timestamp true
log_timestamp_format %Y-%m-%dT%H:%M:%S

listener {self._port} {self._host}
protocol mqtt

listener {self._tls_port} {self._host}
protocol mqtt
cafile {d / "ca.crt"}
certfile {d / "server.crt"}
keyfile {d / "server.key"}
require_certificate false
"""
        self.config_file.write_text(config)

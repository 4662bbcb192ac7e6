"""A throwaway single-node SLURM cluster for the tests: Debian's Slurm with munge, and
MariaDB + slurmdbd for accounting, every daemon started by this module in one temporary
directory and stopped by its PID.

Accounting is not optional: without slurmdbd `sacct` fails, and submitit then never learns
that a cancelled or killed job is over (its `result()` waits forever).

Nothing here uses systemd or cgroups (proctrack/linuxproc, task/none,
jobacct_gather/none), so it runs as root in a plain container. `python tests/slurm_cluster.py`
starts a cluster and keeps it up until Ctrl-C or SIGTERM, printing the SLURM_CONF to export.
"""
from __future__ import annotations

import fcntl
import os
import pwd
import shutil
import socket
import subprocess
import time
from pathlib import Path

# What each missing program needs installed (Debian bookworm's package names).
PROGRAMS = {"slurmctld": "slurmctld", "slurmd": "slurmd", "sbatch": "slurm-client", "sacct": "slurm-client",
            "munged": "munge", "slurmdbd": "slurmdbd", "mariadbd": "mariadb-server",
            "mariadb-install-db": "mariadb-server"}
PACKAGES = ("slurm-wlm", "munge", "slurmdbd", "mariadb-server")
CLUSTER = "it2exp"
PARTITION = "cpu"  # the partition name the README's commands pass


class Unavailable(Exception):
    """The cluster cannot be had on this machine (the message is one line: why)."""


def _run(*cmd, env=None, timeout=60, check=True) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {(proc.stderr or proc.stdout).strip()[-2000:]}")
    return proc


def _missing() -> list[str]:
    return sorted({pkg for prog, pkg in PROGRAMS.items() if shutil.which(prog) is None
                   and not Path("/usr/sbin", prog).exists()})


def ensure_installed() -> float:
    """Install the packages when a program is missing; returns the seconds it took (0: none).

    Raises Unavailable when they are missing and cannot be installed (not root, no apt)."""
    missing = _missing()
    if not missing:
        return 0.0
    if os.geteuid() != 0:
        raise Unavailable(f"SLURM is not installed ({', '.join(missing)}) and installing it needs root")
    if shutil.which("apt-get") is None:
        raise Unavailable(f"SLURM is not installed ({', '.join(missing)}) and there is no apt-get")
    started = time.monotonic()
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    # Package scripts must not start system services (munge, mariadb) that this module does
    # not own: Debian's policy-rc.d convention, exit code 101 = "action forbidden".
    policy = Path("/usr/sbin/policy-rc.d")
    own_policy = not policy.exists()
    if own_policy:
        policy.write_text("#!/bin/sh\nexit 101\n")
        policy.chmod(0o755)
    try:
        if _run("apt-cache", "show", "slurm-wlm", check=False).returncode != 0:
            _run("apt-get", "update", "-q", env=env, timeout=600)
        proc = _run("apt-get", "install", "-y", "-q", "--no-install-recommends", *PACKAGES, env=env,
                    timeout=1200, check=False)
    finally:
        if own_policy:
            policy.unlink()
    if proc.returncode != 0:
        tail = " ".join((proc.stderr or proc.stdout).split())[-300:]
        raise Unavailable(f"apt-get install {' '.join(PACKAGES)} failed: {tail}")
    return time.monotonic() - started


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(what: str, ready, timeout: float, procs=()) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, proc in procs:
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with code {proc.returncode} while waiting for {what}")
        if ready():
            return
        time.sleep(0.2)
    raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")


class Cluster:
    """One node (this machine, at 127.0.0.1), one partition `cpu`, accounting via slurmdbd.

    `start()` brings it up and sets nothing in this process; `env` is the environment to run
    SLURM commands (and it2exp-run with submitit_slurm) against it.
    """

    def __init__(self, root: Path):
        self.root = Path(root).absolute()
        self.cpus = os.cpu_count() or 1
        self.conf = self.root / "slurm.conf"
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.node = socket.gethostname().split(".")[0]
        # munged listens on munge's default socket (with this cluster's own key): with
        # AuthInfo=socket=<elsewhere>, Slurm 22.05's sacctmgr still used the default one
        # for its connection to slurmdbd.
        self.munge_socket = Path("/run/munge/munge.socket.2")
        self._machine_lock = None

    @property
    def env(self) -> dict:
        return dict(os.environ, SLURM_CONF=str(self.conf))

    def _spawn(self, name: str, *cmd, user=None) -> subprocess.Popen:
        log = open(self.root / "log" / f"{name}.out", "ab")
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=self.env, user=user)
        log.close()
        self.procs.append((name, proc))
        return proc

    def _log_tail(self, lines: int = 15) -> str:
        out = []
        for path in sorted((self.root / "log").glob("*")):
            text = path.read_text(errors="replace").splitlines()[-lines:]
            out.append(f"--- {path.name}\n" + "\n".join(text))
        return "\n".join(out)

    def start(self, timeout: float = 60) -> float:
        """Start munged, MariaDB, slurmdbd, slurmctld and slurmd; returns the seconds until
        `scontrol ping` says UP and the node is idle. On failure every started daemon is
        stopped and the error carries the daemons' log tails."""
        started = time.monotonic()
        self._hold_machine()
        try:
            self._start(timeout)
        except BaseException as exc:
            self.stop()
            if isinstance(exc, Exception):
                raise RuntimeError(f"the SLURM cluster in {self.root} did not come up: {exc}\n{self._log_tail()}") from exc
            raise
        return time.monotonic() - started

    def _hold_machine(self) -> None:
        """One cluster per machine at a time: its munge socket and ports are the machine's
        (two test sessions at once, e.g. two clones, would stop each other's munged). A
        second one waits here, under an flock the kernel releases if the holder dies."""
        self._machine_lock = open("/run/it2exp-slurm-cluster.lock", "w")
        try:
            fcntl.flock(self._machine_lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print("SLURM: another test cluster runs on this machine; waiting for it to stop", flush=True)
            fcntl.flock(self._machine_lock, fcntl.LOCK_EX)

    def _start(self, timeout: float) -> None:
        root = self.root
        for sub in ("log", "munge", "db", "state", "spool", "run"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        ports = {k: _free_port() for k in ("db", "dbd", "ctld", "slurmd")}

        # munge: its own key and socket, run as the munge user (munged insists on owning them)
        munge = pwd.getpwnam("munge")
        key = root / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        for path in (root / "munge", key):
            os.chown(path, munge.pw_uid, munge.pw_gid)
        root.chmod(0o755)  # munged reads its key from here
        self.munge_socket.parent.mkdir(mode=0o755, exist_ok=True)
        os.chown(self.munge_socket.parent, munge.pw_uid, munge.pw_gid)
        m = self._spawn("munged", "munged", "--foreground", f"--key-file={key}", f"--socket={self.munge_socket}",
                        f"--pid-file={root / 'munge' / 'munged.pid'}", f"--log-file={root / 'munge' / 'munged.log'}",
                        f"--seed-file={root / 'munge' / 'munged.seed'}", user="munge")
        _wait("munged", lambda: _run("munge", "-n", check=False).returncode == 0, timeout, [("munged", m)])

        # MariaDB: a fresh datadir, TCP on 127.0.0.1 only, root without a password
        db = root / "db"
        _run("mariadb-install-db", f"--datadir={db / 'data'}", "--user=root", "--auth-root-authentication-method=normal",
             "--skip-test-db", timeout=120)
        d = self._spawn("mariadbd", "mariadbd", "--no-defaults", f"--datadir={db / 'data'}", "--user=root",
                        "--bind-address=127.0.0.1", f"--port={ports['db']}", f"--socket={db / 'mysqld.sock'}",
                        f"--pid-file={db / 'mysqld.pid'}", "--skip-name-resolve", "--innodb-buffer-pool-size=16M")
        _wait("MariaDB", lambda: _accepts(ports["db"]), timeout, [("mariadbd", d)])

        auth = "AuthType=auth/munge\n"
        dbd_conf = root / "slurmdbd.conf"
        dbd_conf.write_text(
            f"{auth}DbdAddr=127.0.0.1\nDbdHost=localhost\nDbdPort={ports['dbd']}\nSlurmUser=root\n"
            f"LogFile={root / 'log' / 'slurmdbd.log'}\nPidFile={root / 'run' / 'slurmdbd.pid'}\n"
            f"StorageType=accounting_storage/mysql\nStorageHost=127.0.0.1\nStoragePort={ports['db']}\n"
            f"StorageUser=root\nStorageLoc=slurm_acct_db\n")
        dbd_conf.chmod(0o600)  # slurmdbd refuses a readable config (it holds the DB credentials)
        self.conf.write_text(
            f"ClusterName={CLUSTER}\nSlurmctldHost={self.node}(127.0.0.1)\nSlurmUser=root\n{auth}"
            f"SlurmctldPort={ports['ctld']}\nSlurmdPort={ports['slurmd']}\n"
            f"StateSaveLocation={root / 'state'}\nSlurmdSpoolDir={root / 'spool'}\n"
            f"SlurmctldPidFile={root / 'run' / 'slurmctld.pid'}\nSlurmdPidFile={root / 'run' / 'slurmd.pid'}\n"
            f"SlurmctldLogFile={root / 'log' / 'slurmctld.log'}\nSlurmdLogFile={root / 'log' / 'slurmd.log'}\n"
            "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n"
            "SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nMailProg=/bin/true\n"
            f"AccountingStorageType=accounting_storage/slurmdbd\nAccountingStorageHost=127.0.0.1\n"
            f"AccountingStoragePort={ports['dbd']}\nJobCompType=jobcomp/none\n"
            # a cancelled or timed-out job is SIGKILLed 5 s after its SIGTERM (default 30 s)
            "KillWait=5\nReturnToService=2\nSlurmctldTimeout=30\nSlurmdTimeout=30\n"
            f"NodeName={self.node} NodeAddr=127.0.0.1 CPUs={self.cpus} RealMemory={_memory_mib()} State=UNKNOWN\n"
            f"PartitionName={PARTITION} Nodes={self.node} Default=YES MaxTime=INFINITE State=UP\n")
        b = self._spawn("slurmdbd", "slurmdbd", "-D")  # reads slurmdbd.conf beside $SLURM_CONF
        _wait("slurmdbd", lambda: _accepts(ports["dbd"]), timeout, [("slurmdbd", b)])
        _run("sacctmgr", "-i", "add", "cluster", CLUSTER, env=self.env)

        c = self._spawn("slurmctld", "slurmctld", "-D", "-i", "-f", str(self.conf))
        _wait("scontrol ping UP", lambda: "UP" in _run("scontrol", "ping", env=self.env, check=False).stdout,
              timeout, [("slurmctld", c)])
        s = self._spawn("slurmd", "slurmd", "-D", "-N", self.node, "-f", str(self.conf))
        _wait("the node to be idle", lambda: _run("sinfo", "-h", "-o", "%T", env=self.env,
                                                  check=False).stdout.split() == ["idle"],
              timeout, [("slurmctld", c), ("slurmd", s)])

    def stop(self) -> None:
        """Cancel what is still queued, then stop every daemon this object started, newest
        first (SIGTERM, SIGKILL after 15 s)."""
        if any(name == "slurmctld" and p.poll() is None for name, p in self.procs):
            _run("scancel", "--user=root", env=self.env, check=False)
            deadline = time.monotonic() + 15
            while time.monotonic() < deadline and _run("squeue", "-h", env=self.env, check=False).stdout.strip():
                time.sleep(0.5)
        for _, proc in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        self.procs.clear()
        if self._machine_lock is not None:
            self._machine_lock.close()  # releases the flock
            self._machine_lock = None


def _memory_mib() -> int:
    """This machine's memory in MiB (the node's RealMemory: jobs ask for mem_gb)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2**20


def _accepts(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


if __name__ == "__main__":
    import signal
    import tempfile

    signal.signal(signal.SIGTERM, signal.default_int_handler)  # `kill PID` stops it cleanly too
    signal.signal(signal.SIGINT, signal.default_int_handler)
    print(f"installed in {ensure_installed():.1f} s", flush=True)
    cluster = Cluster(Path(tempfile.mkdtemp(prefix="it2exp-slurm-")))
    print(f"cluster up in {cluster.start():.1f} s: export SLURM_CONF={cluster.conf}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        cluster.stop()

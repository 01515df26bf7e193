"""The systemd unit that runs the deployed firmware (``arcflight-firmware.service``).

The unit runs ``TARGET/current/venv/bin/python -m firmware`` (``current`` is the active release,
so switching releases is a symlink and a restart; the unit does not change between versions):

* the serial devices: ordered after their device units (``dev-ttyAMA0.device``: udev tags ttys
  for systemd) and named in the command line;
* real time: SCHED_FIFO at the asked priority from exec on (``CPUSchedulingPolicy=``), the right
  to it for the firmware's own call (``LimitRTPRIO=``), the loop pinned (``CPUAffinity=``),
  memory lockable;
* ``ExecStartPre=`` the firmware's own ``--check`` with the same arguments, so a start with a
  missing device or invalid parameters fails with the reason in the journal;
* ``Type=notify``: the unit is active only once the firmware's loop has run a cycle and said so
  (sd_notify ``READY=1``), within 60 s of the start;
* restart on failure after 1 s, at most 5 starts in 60 s; stop by SIGINT (the firmware closes
  its devices; exit 130 is a clean stop);
* stdout/stderr to the journal (``journalctl -u arcflight-firmware``).
"""
from __future__ import annotations

from dataclasses import dataclass

UNIT_NAME = "arcflight-firmware.service"


@dataclass(frozen=True)
class FirmwareConfig:
    """The deployed firmware's command line (``python -m firmware`` arguments)."""
    vehicle: str = "hquad"
    gains: str = "hquad"
    fc: str = "/dev/ttyAMA0"
    fc_baud: int = 921600
    radio: str = "/dev/ttyUSB0"
    radio_baud: int = 115200
    actuators: str = "/dev/ttyACM0"
    actuators_baud: int | None = None      # None: the vehicle file's (params/link_schema.actuator_baud)
    rt_priority: int | None = 80
    cpu: int | None = None
    manipulator: bool = False

    def args(self, target_dir: str) -> list[str]:
        a = ["--vehicle", self.vehicle, "--gains", self.gains, "--fc", self.fc, "--fc-baud", str(self.fc_baud),
             "--radio", self.radio, "--radio-baud", str(self.radio_baud), "--actuators", self.actuators,
             "--params-file", f"{target_dir}/state/params.json", "--signing-key", signing_key_path(target_dir)]
        if self.actuators_baud is not None:
            a += ["--actuators-baud", str(self.actuators_baud)]
        if self.rt_priority is not None:
            a += ["--rt-priority", str(self.rt_priority)]
        if self.cpu is not None:
            a += ["--cpu", str(self.cpu)]
        if self.manipulator:
            a.append("--manipulator")
        return a

    @property
    def devices(self) -> tuple[str, str, str]:
        return self.fc, self.radio, self.actuators


def signing_key_path(target_dir: str) -> str:
    """Where the deployment puts the radio's signing key on the target (0600; docs/radio.md, "Signing")."""
    return f"{target_dir}/state/signing.key"


def device_unit(path: str) -> str:
    """systemd's unit name of a device path (``systemd-escape --path --suffix=device``)."""
    trimmed = path.strip("/")
    out = []
    for i, ch in enumerate(trimmed):
        if ch == "/":
            out.append("-")
        elif ch.isascii() and (ch.isalnum() or ch in ":_" or (ch == "." and i > 0)):
            out.append(ch)
        else:
            out.extend(f"\\x{b:02x}" for b in ch.encode())
    return "".join(out) + ".device"


def _quote(args: list[str]) -> str:
    """A command line as systemd reads it (double quotes where needed; no shell)."""
    return " ".join(a if a and all(c.isalnum() or c in "/._-:=+," for c in a) else
                    '"' + a.replace("\\", "\\\\").replace('"', '\\"') + '"' for a in args)


def render(cfg: FirmwareConfig, target_dir: str, user: str, groups: list[str]) -> str:
    """The unit file's text."""
    python = f"{target_dir}/current/venv/bin/python"
    fw = cfg.args(target_dir)
    devices = " ".join(device_unit(d) for d in cfg.devices)
    lines = [
        "# written by `make deploy` (tools/deploy); docs/deploy.md",
        "[Unit]",
        f"Description=arcflight firmware: 300 Hz onboard loop of {cfg.vehicle}",
        f"After={devices}",
        f"Wants={devices}",
        "StartLimitIntervalSec=60",
        "StartLimitBurst=5",
        "",
        "[Service]",
        "Type=notify",          # active once the 300 Hz loop runs (READY=1, firmware/hal/notify.py)
        "NotifyAccess=main",
        "TimeoutStartSec=60",
        f"User={user}",
    ]
    if groups:
        lines.append(f"SupplementaryGroups={' '.join(groups)}")
    lines += [
        f"WorkingDirectory={target_dir}/state",
        "Environment=PYTHONUNBUFFERED=1",
        f"Environment=ARCFLIGHT_CACHE={target_dir}/current/cache",
        f"ExecStartPre={_quote([python, '-m', 'firmware', '--check', '--check-seconds', '0.5', *fw])}",
        f"ExecStart={_quote([python, '-m', 'firmware', *fw])}",
        "Restart=on-failure",
        "RestartSec=1",
        "KillSignal=SIGINT",
        "SuccessExitStatus=130",
        "TimeoutStopSec=5",
    ]
    if cfg.rt_priority is not None:
        lines += ["CPUSchedulingPolicy=fifo", f"CPUSchedulingPriority={cfg.rt_priority}",
                  f"LimitRTPRIO={cfg.rt_priority}"]
    if cfg.cpu is not None:
        lines.append(f"CPUAffinity={cfg.cpu}")
    lines += [
        "LimitMEMLOCK=infinity",
        "NoNewPrivileges=yes",
        "PrivateTmp=yes",
        "StandardOutput=journal",
        "StandardError=journal",
        "SyslogIdentifier=arcflight-firmware",
        "",
        "[Install]",
        "WantedBy=multi-user.target",
        "",
    ]
    return "\n".join(lines)


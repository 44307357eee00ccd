"""The companion's folder for what must survive a restart: the operator command ids it
obeyed (:mod:`companion.obeyed_log`).

``state_dir`` in the config (``{id}``: the vehicle id), else
``$XDG_STATE_HOME/swarm-companion/<swarm>/vehicle<id>`` (``~/.local/state`` without it).
The folder is made 0700 and used only if it is ours alone (a real folder, ours, writable by
nobody else): another local user who could write there could make us forget the ids (and
obey a replay). Without a usable folder the daemon says so once and keeps them in memory
only (as before: a restart forgets them).
"""

from __future__ import annotations

import logging
import os
import stat
from pathlib import Path

from companion.config import CompanionConfig

log = logging.getLogger("companion")

OBEYED = "obeyed-commands"


def default_dir(swarm: str, vehicle: int) -> Path:
    root = os.environ.get("XDG_STATE_HOME")
    base = Path(root) if root else Path.home() / ".local" / "state"
    return base / "swarm-companion" / swarm / f"vehicle{vehicle}"


def state_dir(cfg: CompanionConfig, vehicle: int) -> Path | None:
    """The vehicle's state folder, made if needed; None (logged) when it cannot be used."""
    folder: Path | None = None
    try:
        folder = (
            Path(cfg.state_dir.replace("{id}", str(vehicle)))
            if cfg.state_dir
            else default_dir(cfg.swarm, vehicle)
        )
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = folder.lstat()
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
            why = "not a folder of ours"
        elif st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            why = f"mode {stat.S_IMODE(st.st_mode):04o} lets others write there"
        else:
            return folder
    except OSError as err:
        why = err.strerror or str(err)
    except RuntimeError as err:  # Path.home(): no HOME and no passwd entry for our uid
        why = str(err)
    log.warning(
        "vehicle %d: state folder %s cannot be used (%s): obeyed command ids are kept in "
        "memory only (a restart forgets them)", vehicle, folder or "(none)", why,
    )  # fmt: skip
    return None

"""W&B runs that neither trace back nor hang: online only with a key (one line, before any work), the server
awaited at most `init_timeout` seconds, then the run logs offline with one warning (`wandb sync` uploads it).

Used by train.py's logger (conf/logger/wandb.yaml builds WandbLogger below) and by report.py/eval.py's runs
(init_run). The key is looked up as wandb.init itself does, without the network: WANDB_API_KEY (or an
identity token file), the netrc entry for the W&B host, the api_key of wandb's settings file.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from typing import Any

from lightning.pytorch.loggers import WandbLogger as LightningWandbLogger

from cream.errors import CreamError, one_line
from cream.settings.nodes import to_dict
from cream.settings.report_keys import INIT_TIMEOUT_S  # noqa: F401  (the commands' default, re-exported)

log = logging.getLogger(__name__)

OFFLINE_MODES = ("offline", "dryrun", "disabled")  # WANDB_MODE values that keep wandb off the network


def online(offline: Any) -> bool:
    """The run talks to the W&B server: its config says online and WANDB_MODE does not say otherwise."""
    return not offline and os.environ.get("WANDB_MODE", "").strip().lower() not in OFFLINE_MODES


def has_key() -> bool:
    """W&B credentials are configured for the W&B host (WANDB_BASE_URL), found without the network."""
    if os.environ.get("WANDB_API_KEY") or os.environ.get("WANDB_IDENTITY_TOKEN_FILE"):
        return True
    try:  # what wandb.init reads: the netrc entry of its host, or its settings file's api_key
        from wandb.sdk import wandb_setup
        from wandb.sdk.lib.wbauth import read_netrc_auth
    except ImportError:  # another wandb layout: let wandb.init look for itself
        return True
    settings = wandb_setup.singleton().settings
    try:
        return bool(read_netrc_auth(host=settings.base_url) or settings.api_key)
    except Exception:  # wandb.errors.AuthenticationError: a netrc entry that is no API key
        return False


def check_online(offline: Any, init_timeout: Any, where: str) -> float:
    """The seconds an online run waits for the server; one line for a bad init_timeout or an online run
    without a key (`where`: the config node, e.g. logger.wandb)."""
    number = isinstance(init_timeout, int | float) and not isinstance(init_timeout, bool)
    if not number or not math.isfinite(init_timeout) or init_timeout <= 0:
        raise CreamError(
            f"{where}.init_timeout must be a number of seconds > 0, got {init_timeout!r} "
            f"(e.g. {where}.init_timeout={INIT_TIMEOUT_S:.0f})"
        )
    if online(offline) and not has_key():
        raise CreamError(
            f"W&B online needs a key: run `wandb login`, set WANDB_API_KEY, or use {where}.offline=true"
        )
    return float(init_timeout)


def _settings(settings: Any, timeout: float) -> dict[str, Any]:
    node = to_dict(settings)  # a config node (Hydra passes one), or a dict
    return {**dict(node or {}), "init_timeout": timeout}


def going_offline(err: BaseException, timeout: float, where: str) -> None:
    """Raise one line for a refused key; otherwise the one warning before a run falls back to offline."""
    from wandb.errors import AuthenticationError

    if isinstance(err, AuthenticationError):
        raise CreamError(
            f"W&B refused the API key ({one_line(err)}): run `wandb login --relogin`, or use "
            f"{where}.offline=true"
        ) from err
    log.warning(
        "W&B server not reached within %.0f s (%s): logging offline instead; upload the run later with "
        "`wandb sync <run folder>/wandb/offline-run-*` (%s.init_timeout sets the wait)",
        timeout,
        one_line(err),
        where,
    )


class WandbLogger(LightningWandbLogger):
    """Lightning's W&B logger, online only with a key (refused in one line when it is built), the server
    awaited at most `init_timeout` s when the run starts, then offline with one warning."""

    def __init__(
        self, *args: Any, offline: bool = False, init_timeout: float = INIT_TIMEOUT_S, **kwargs: Any
    ) -> None:
        self._init_timeout = check_online(offline, init_timeout, "logger.wandb")
        settings = _settings(kwargs.pop("settings", None), self._init_timeout)
        super().__init__(*args, offline=offline, settings=settings, **kwargs)

    @property
    def experiment(self) -> Any:
        from wandb.errors import CommError

        try:
            return super().experiment
        except CommError as err:
            if self._offline:
                raise
            going_offline(err, self._init_timeout, "logger.wandb")
            self._offline = True  # Lightning's own switch (WANDB_MODE) and wandb.init's
            self._wandb_init["mode"] = "offline"
            return super().experiment


def init_run(wcfg: Any, where: str, **kwargs: Any) -> Any:
    """wandb.init for report.py / eval.py (`wcfg`: their wandb settings or node), online as WandbLogger is."""
    import wandb
    from wandb.errors import CommError

    timeout = check_online(wcfg.offline, getattr(wcfg, "init_timeout", INIT_TIMEOUT_S), where)
    settings = {"init_timeout": timeout}
    if not online(wcfg.offline):
        return wandb.init(mode="offline", settings=settings, **kwargs)
    try:
        return wandb.init(mode="online", settings=settings, **kwargs)
    except CommError as err:
        going_offline(err, timeout, where)
        return wandb.init(mode="offline", settings=settings, **kwargs)


def check_logger(logger: Mapping[str, Any]) -> None:
    """train.py's W&B logger (`logger`: the logger group), checked as WandbLogger checks it, before any work
    (a teacher, the data)."""
    node = (logger or {}).get("wandb")
    if isinstance(node, Mapping) and "_target_" in node:
        check_online(node.get("offline", False), node.get("init_timeout", INIT_TIMEOUT_S), "logger.wandb")

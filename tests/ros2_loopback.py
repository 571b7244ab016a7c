"""The environment of every ROS 2 process the tests and benches start: Fast DDS on loopback only
(`fixtures/fastdds-loopback.xml`: Fast DDS's built-in transports replaced by one UDPv4 transport
bound to 127.0.0.1, discovery sent by unicast to 127.0.0.1), and the check it must pass before
anything starts. Nothing of ROS is imported here."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

PROFILE = Path(__file__).resolve().parent / "fixtures" / "fastdds-loopback.xml"
LOOPBACK = "127.0.0.1"
_NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
# Settings that could send discovery or data elsewhere (peers, a discovery server, another
# profile, other transports): never passed on.
UNSAFE = (
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",
    "ROS_LOCALHOST_ONLY",
    "ROS_SUPER_CLIENT",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_BUILTIN_TRANSPORTS",
    "FASTDDS_ENVIRONMENT_FILE",
    "RMW_FASTRTPS_USE_QOS_FROM_XML",
)


def loopback_env(base: Mapping[str, str] | None = None, domain: int | None = None) -> dict[str, str]:
    """`base` (default: this process's environment) with the loopback settings and a private
    domain id (default: one from the process id, so that runs side by side do not meet)."""
    env = {k: v for k, v in (os.environ if base is None else base).items() if k not in UNSAFE}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(20 + os.getpid() % 80 if domain is None else domain)
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    return env


def _addresses(element: ET.Element | None) -> list[str]:
    return [] if element is None else [(a.text or "").strip() for a in element.iter(f"{_NS}address")]


def profile_problems(path: Path) -> list[str]:
    """What keeps the profile at `path` from holding every participant to loopback."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        return [f"cannot read the Fast DDS profile {path}: {e}"]
    problems = []
    loopback_ids = set()
    for t in root.iter(f"{_NS}transport_descriptor"):
        tid, kind = t.findtext(f"{_NS}transport_id"), t.findtext(f"{_NS}type")
        whitelist = _addresses(t.find(f"{_NS}interfaceWhiteList"))
        if kind == "UDPv4" and whitelist == [LOOPBACK]:
            loopback_ids.add(tid)
        else:
            problems.append(
                f"transport {tid!r}: {kind} with interfaceWhiteList {whitelist}, not UDPv4 on {LOOPBACK}"
            )
    defaults = [p for p in root.iter(f"{_NS}participant") if p.get("is_default_profile") == "true"]
    if len(defaults) != 1:
        return [*problems, f"{len(defaults)} default participant profiles, not 1"]
    rtps = defaults[0].find(f"{_NS}rtps")
    if rtps is None:
        return [*problems, "the default participant has no rtps settings"]
    if (rtps.findtext(f"{_NS}useBuiltinTransports") or "").strip() != "false":
        problems.append("useBuiltinTransports is not false: Fast DDS would add its default transports")
    used = [(e.text or "").strip() for e in rtps.iter(f"{_NS}transport_id")]
    if not used or set(used) - loopback_ids:
        problems.append(
            f"the participant's transports {used} are not all loopback ones {sorted(loopback_ids)}"
        )
    builtin = rtps.find(f"{_NS}builtin")
    for name in ("metatrafficUnicastLocatorList", "initialPeersList"):
        found = _addresses(None if builtin is None else builtin.find(f"{_NS}{name}"))
        if not found or set(found) != {LOOPBACK}:
            problems.append(f"{name}: {found}, not {LOOPBACK} only")
    for name in ("metatrafficMulticastLocatorList", "defaultMulticastLocatorList"):
        if any(e.tag == f"{_NS}{name}" for e in rtps.iter()):
            problems.append(f"{name} is set: discovery or data by multicast")
    return problems


def loopback_problems(env: Mapping[str, str]) -> list[str]:
    """What keeps `env` from holding a ROS 2 process to loopback (empty: nothing)."""
    problems = [f"{k} is set" for k in UNSAFE if k in env]
    want = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    problems += [f"{k} is {env.get(k)!r}, not {v!r}" for k, v in want.items() if env.get(k) != v]
    domain = env.get("ROS_DOMAIN_ID", "")
    if not domain.isdigit() or not 1 <= int(domain) <= 101:  # 0 is everyone's default
        problems.append(f"ROS_DOMAIN_ID is {domain!r}, not a private id from 1 to 101")
    profile = env.get("FASTDDS_DEFAULT_PROFILES_FILE", "")
    if not profile or not os.path.isabs(profile):
        problems.append(f"FASTDDS_DEFAULT_PROFILES_FILE is {profile!r}, not an absolute path")
    else:
        problems += profile_problems(Path(profile))
    return problems

"""Key expressions ``rths/<run>/<node>/<stream>``.

A site's input and output streams live under the site's name (its node name):
``rths/<run>/<site>/target`` (master -> site: targets and control),
``rths/<run>/<site>/feedback`` (site -> master);
``rths/<run>/slaves/target`` (master -> every site: the step's targets in one message);
``rths/<run>/master/state`` (states, control), ``rths/<run>/master/log`` (the recorder's
bundle) and ``rths/<run>/master/link`` (delay-tolerant coupling: per-site link figures over
time, ``LinkStats``), ``rths/<run>/master/quality`` (the integrity monitors per
site over time, ``Quality``), and per node
``rths/<run>/<node>/hello`` (handshake queryable), ``rths/<run>/<node>/alive`` (liveliness),
``rths/<run>/recorder/receipt`` (the master's query after its end/abort: the recorder drains,
closes and fsyncs its file, then answers with what it wrote) and, for slaves,
``rths/<run>/<node>/status`` (the supervisor's lifecycle state);
``rths/<run>/console/arm|start|stop`` (an operator's action from ``rths console``:
``protocol.messages.Operator``; the master takes arm and start, the master and every slave's
supervisor take stop).
"""

from __future__ import annotations

ROOT = "rths"
_BAD = set("/*$#?@ \t")


def _check(part: str, what: str) -> str:
    if not part or set(part) & _BAD:
        raise ValueError(f"{what} {part!r} is not a valid key chunk")
    return part


def key(run: str, node: str, stream: str) -> str:
    return f"{ROOT}/{_check(run, 'run')}/{_check(node, 'node')}/{_check(stream, 'stream')}"


def target(run: str, slave: str) -> str:
    return key(run, slave, "target")


def targets(run: str) -> str:
    """The combined targets of both slaves (one put per step)."""
    return key(run, "slaves", "target")


def feedback(run: str, slave: str) -> str:
    return key(run, slave, "feedback")


def state(run: str) -> str:
    return key(run, "master", "state")


def link(run: str) -> str:
    """The master's per-site link figures over time (``LinkStats``, delay-tolerant only)."""
    return key(run, "master", "link")


def quality(run: str) -> str:
    """The master's integrity monitors per site over time (``Quality``, every coupling)."""
    return key(run, "master", "quality")


def hello(run: str, node: str) -> str:
    return key(run, node, "hello")


def receipt(run: str) -> str:
    """The recorder's queryable: the master asks with its sent counts and the test's summary,
    the recorder answers, after closing and fsyncing the file, with its written counts."""
    return key(run, "recorder", "receipt")


def alive(run: str, node: str) -> str:
    return key(run, node, "alive")


def status(run: str, node: str) -> str:
    """A slave's supervisor state (protocol.messages.Status)."""
    return key(run, node, "status")


def status_all(run: str) -> str:
    return f"{ROOT}/{_check(run, 'run')}/*/status"


def all_of_run(run: str) -> str:
    return f"{ROOT}/{_check(run, 'run')}/**"


def hello_all(run: str) -> str:
    return f"{ROOT}/{_check(run, 'run')}/*/hello"


CONSOLE = "console"  # the operator console's node name (and certificate common name)
OPERATOR_ACTIONS = ("arm", "start", "stop")


def operator(run: str, action: str) -> str:
    """``rths/<run>/console/<action>``: an operator's arm, start or stop (``Operator``)."""
    if action not in OPERATOR_ACTIONS:
        raise ValueError(f"operator action {action!r}: one of {', '.join(OPERATOR_ACTIONS)}")
    return key(run, CONSOLE, action)


def split(k: str) -> tuple[str, str, str]:
    """``rths/<run>/<node>/<stream>`` -> (run, node, stream)."""
    parts = k.split("/")
    if len(parts) != 4 or parts[0] != ROOT:
        raise ValueError(f"not an rths key: {k!r}")
    return parts[1], parts[2], parts[3]

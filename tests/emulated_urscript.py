"""An emulated UR controller that runs exactly the URScript subset graphcal's recording programs are written in.

Strict as :mod:`tests.emulated_rapid`: a line it does not know, a function
it does not have, an integer beyond 32 bits, an expression beyond the few
forms the programs use: each refused. ``movej`` goes to the joints given
(the shadow robot: ``reading(index)`` gives what
``get_actual_joint_positions()`` returns at the index-th move), the socket
functions use a real TCP socket, ``popup`` calls the operator (the test's
hook), ``sleep`` is counted, not slept.
"""

from __future__ import annotations

import ast
import math
import re
import socket
from dataclasses import dataclass, field
from typing import Callable

from tests.emulated_rapid import Refused

NAME = r"[a-z_][a-z0-9_]*"
PATTERNS = [(kind, re.compile(p)) for kind, p in [
    ("def", rf"def ({NAME})\(([a-z_, ]*)\):"), ("if", r"if (.+):"), ("elif", r"elif (.+):"), ("else", r"else:"),
    ("while", r"while (.+):"), ("end", r"end"), ("return", r"return (.+)"), ("halt", r"halt"),
    ("global", rf"global ({NAME}) = (.+)"), ("assign", rf"({NAME}) = (.+)"),
    ("tcp", r"set_tcp\(p\[([^\]]*)\]\)"), ("call", rf"({NAME})\((.*)\)"),
]]
NODES = (ast.Expression, ast.Constant, ast.Name, ast.Load, ast.List, ast.Subscript, ast.BinOp, ast.Add, ast.Sub,
         ast.Mult, ast.UnaryOp, ast.Not, ast.USub, ast.BoolOp, ast.And, ast.Or, ast.Compare, ast.Eq, ast.Gt,
         ast.GtE, ast.Lt, ast.LtE, ast.Call, ast.keyword)


class _Halt(Exception):
    pass


class _Return(Exception):
    def __init__(self, value) -> None:
        self.value = value


def _expr(text: str):
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise Refused(f"cannot read the expression '{text}'") from None
    for node in ast.walk(tree):
        if not isinstance(node, NODES):
            raise Refused(f"an expression form the emulated controller does not know: {type(node).__name__} "
                          f"in '{text}'")
    return tree.body


def _parse(lines: list[str], pos: int, ends: tuple[str, ...]):
    out = []
    while pos < len(lines):
        line = lines[pos]
        for kind, pattern in PATTERNS:
            m = pattern.fullmatch(line)
            if m:
                break
        else:
            raise Refused(f"a statement the emulated controller does not know: '{line}'")
        if kind in ends:
            return out, pos
        groups = m.groups()
        if kind == "def":
            body, pos = _parse(lines, pos + 1, ("end",))
            out.append(("def", groups[0], [p.strip() for p in groups[1].split(",") if p.strip()], body))
        elif kind == "if":
            branches, cond = [], _expr(groups[0])
            while True:
                body, pos = _parse(lines, pos + 1, ("elif", "else", "end"))
                branches.append((cond, body))
                closing = PATTERNS_BY_KIND(lines[pos])
                if closing[0] == "end":
                    break
                cond = _expr(closing[1]) if closing[0] == "elif" else None
            out.append(("ifblock", branches))
        elif kind == "while":
            body, pos = _parse(lines, pos + 1, ("end",))
            out.append(("while", _expr(groups[0]), body))
        elif kind in ("elif", "else", "end"):
            raise Refused(f"a stray '{line}'")
        elif kind in ("global", "assign"):
            out.append((kind, groups[0], _expr(groups[1])))
        elif kind == "return":
            out.append(("return", _expr(groups[0])))
        elif kind == "call":
            out.append(("call", _expr(line)))
        elif kind == "tcp":
            out.append(("tcp", [float(v) for v in groups[0].split(",")]))
        else:
            out.append((kind,))
        pos += 1
    if ends:
        raise Refused(f"no '{ends[-1]}'")
    return out, pos


def PATTERNS_BY_KIND(line: str):
    for kind, pattern in PATTERNS:
        m = pattern.fullmatch(line)
        if m:
            return (kind, *m.groups())
    raise Refused(f"a statement the emulated controller does not know: '{line}'")  # pragma: no cover


@dataclass
class Controller:
    """Runs a URScript program: ``reading(index)`` gives the joints (rad) at the index-th ``movej`` (0-based)."""

    text: str
    reading: Callable[[int], list[float]]
    on_popup: Callable[["Controller", str], None] = lambda c, text: None
    on_send: Callable[["Controller", str], None] = lambda c, s: None
    popups: list[str] = field(default_factory=list)
    slept: float = 0.0
    moves: int = 0

    def __post_init__(self) -> None:
        lines = [ln.strip() for ln in self.text.splitlines()]
        lines = [ln for ln in lines if ln and not ln.startswith("#")]
        program, end = _parse(lines, 0, ())
        if len(program) != 1 or program[0][0] != "def":
            raise Refused("a URScript program is one def ... end")
        self.main = program[0]
        self.functions: dict[str, tuple] = {}
        self.globals: dict[str, object] = {}
        self.sockets: dict[str, socket.socket] = {}
        self.buffers: dict[str, bytes] = {}
        self.position: int | None = None
        self.tcp: list[float] | None = None
        self.payload: float | None = None
        self.outputs: dict[int, bool] = {}

    def run(self) -> None:
        try:
            self.block(self.main[3], None)
        except _Halt:
            pass

    def block(self, statements: list, frame: dict | None) -> None:
        for st in statements:
            kind = st[0]
            if kind == "def":
                if frame is not None:
                    raise Refused("a def inside a function")
                self.functions[st[1]] = st
            elif kind == "ifblock":
                for cond, body in st[1]:
                    if cond is None or self._bool(self.eval(cond, frame)):
                        self.block(body, frame)
                        break
            elif kind == "while":
                while self._bool(self.eval(st[1], frame)):
                    self.block(st[2], frame)
            elif kind == "global":
                self.globals[st[1]] = self.eval(st[2], frame)
            elif kind == "assign":
                if frame is None:
                    raise Refused("a local assignment outside a function")
                frame[st[1]] = self.eval(st[2], frame)
            elif kind == "return":
                raise _Return(self.eval(st[1], frame))
            elif kind == "halt":
                raise _Halt()
            elif kind == "tcp":
                self.tcp = st[1]
            elif kind == "call":
                self.eval(st[1], frame)

    @staticmethod
    def _bool(value) -> bool:
        if not isinstance(value, bool):
            raise Refused(f"a condition that is not a bool: {value!r}")
        return value

    def eval(self, node, frame):
        if isinstance(node, ast.Constant):
            if not isinstance(node.value, (bool, int, float, str)):
                raise Refused(f"a constant {node.value!r}")
            return node.value
        if isinstance(node, ast.Name):
            if frame is not None and node.id in frame:
                return frame[node.id]
            if node.id in self.globals:
                return self.globals[node.id]
            raise Refused(f"an unknown name {node.id}")
        if isinstance(node, ast.List):
            return [self.eval(e, frame) for e in node.elts]
        if isinstance(node, ast.Subscript):
            return self.eval(node.value, frame)[self._int(self.eval(node.slice, frame))]
        if isinstance(node, ast.UnaryOp):
            value = self.eval(node.operand, frame)
            return (not self._bool(value)) if isinstance(node.op, ast.Not) else -value
        if isinstance(node, ast.BoolOp):
            values = [self._bool(self.eval(v, frame)) for v in node.values]
            return all(values) if isinstance(node.op, ast.And) else any(values)
        if isinstance(node, ast.BinOp):
            a, b = self.eval(node.left, frame), self.eval(node.right, frame)
            if isinstance(a, (str, bool, list)) or isinstance(b, (str, bool, list)):
                raise Refused(f"arithmetic on {a!r} and {b!r}")
            out = a + b if isinstance(node.op, ast.Add) else a - b if isinstance(node.op, ast.Sub) else a * b
            return self._int(out) if isinstance(out, int) else out
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1:
                raise Refused("a chained comparison")
            a, b = self.eval(node.left, frame), self.eval(node.comparators[0], frame)
            op = type(node.ops[0])
            return {ast.Eq: a == b, ast.Gt: a > b, ast.GtE: a >= b, ast.Lt: a < b, ast.LtE: a <= b}[op]
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise Refused("a call of something that is not a name")
            args = [self.eval(a, frame) for a in node.args]
            kwargs = {k.arg: self.eval(k.value, frame) for k in node.keywords}
            return self.call(node.func.id, args, kwargs)
        raise Refused(f"expression {type(node).__name__}")  # pragma: no cover

    @staticmethod
    def _int(value: int) -> int:
        if not isinstance(value, int) or abs(value) > 2**31 - 1:
            raise Refused(f"an integer beyond 32 bits: {value!r}")
        return value

    def call(self, name: str, args: list, kwargs: dict):
        user = self.functions.get(name)
        if user is not None:
            if kwargs or len(args) != len(user[2]):
                raise Refused(f"{name} takes {len(user[2])} argument(s)")
            try:
                self.block(user[3], dict(zip(user[2], args, strict=True)))
            except _Return as r:
                return r.value
            return None
        builtin = getattr(self, f"_{name}", None)
        if builtin is None:
            raise Refused(f"a function the emulated controller does not know: {name}")
        return builtin(*args, **kwargs)

    # ------------------------------------------------------------ built-ins (the Script Manual's)
    def _movej(self, q, a, v, r=0.0):
        if len(q) != 6 or not all(isinstance(x, float) for x in q) or not (0 < a and 0 < v and r >= 0):
            raise Refused(f"movej({q}, a={a}, v={v}, r={r})")
        self.position = self.moves
        self.moves += 1

    def _get_actual_joint_positions(self):
        if self.position is None:
            raise Refused("get_actual_joint_positions() before any move")
        return [float(v) for v in self.reading(self.position)]

    def _set_payload(self, mass, cog):
        if not mass > 0 or len(cog) != 3:
            raise Refused("set_payload needs a mass and a centre of gravity")
        self.payload = mass

    def _sleep(self, t):
        self.slept += t

    def _sync(self):
        pass

    def _popup(self, text, title, blocking=False):
        self.popups.append(text)
        if len(self.popups) > 1000:
            raise Refused(f"{len(self.popups)} popups (the last: {text})")
        if blocking:
            self.on_popup(self, text)

    def _textmsg(self, text):
        self.popups.append(text)

    def _set_standard_digital_out(self, n, value):
        self.outputs[self._int(n)] = bool(value)

    def _get_standard_digital_in(self, n):  # the tool changer answers the last output set
        return list(self.outputs.values())[-1]

    def _socket_open(self, host, port, name):
        self._socket_close(name)
        try:
            sock = socket.create_connection((host, self._int(port)), timeout=2.0)
        except OSError:
            return False
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sockets[name], self.buffers[name] = sock, b""
        return True

    def _socket_close(self, name):
        sock = self.sockets.pop(name, None)
        if sock is not None:
            sock.close()

    def _socket_send_string(self, text, name):
        self.on_send(self, text)
        sock = self.sockets.get(name)
        if sock is None:
            return False
        try:
            sock.sendall(str(text).encode("ascii"))
        except OSError:
            return False
        return True

    def _socket_send_line(self, text, name):
        return self._socket_send_string(str(text) + "\n", name)

    def _socket_read_line(self, name, timeout=2.0):
        sock = self.sockets.get(name)
        if sock is None:
            return ""
        sock.settimeout(timeout)
        while b"\n" not in self.buffers[name]:
            try:
                data = sock.recv(4096)
            except OSError:
                data = b""
            if not data:
                return ""
            self.buffers[name] += data
        line, self.buffers[name] = self.buffers[name].split(b"\n", 1)
        return line.decode("ascii").rstrip("\r")

    def _str_find(self, text, target):
        return text.find(target)

    def _str_sub(self, text, index, length=-1):
        if not 0 <= index <= len(text):
            raise Refused(f"str_sub({text!r}, {index}) outside the string")
        return text[index:] if length < 0 else text[index:index + length]

    def _str_cat(self, a, b):
        return f"{a}{b}"

    def _to_str(self, value):
        if isinstance(value, float):
            raise Refused("to_str of a float: its digits are the controller's, not the program's")
        return str(value)

    def _to_num(self, text):
        if not re.fullmatch(r"-?\d+", text.strip()):
            raise Refused(f"to_num({text!r})")
        return self._int(int(text))

    def _floor(self, value):
        return self._int(math.floor(value))

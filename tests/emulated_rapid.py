"""An emulated ABB controller that runs exactly the RAPID subset graphcal's recording modules are written in.

It is strict: a line it does not know, a name longer than 32 characters, a
string longer than 80, a ``StrPart`` outside its string, a ``SoftDeact``
anywhere but where the axes were softened, an error handler that neither
returns nor raises: each stops the run with :class:`Refused`. Moves go to
the jointtarget named (the shadow robot: ``reading(index)`` gives the joints
in degrees that ``CJointT`` returns there); the socket instructions use a
real TCP socket; ``Stop`` and ``TPReadFK`` call the operator (the test's
hooks); ``WaitTime`` is counted, not slept.
"""

from __future__ import annotations

import re
import socket
from dataclasses import dataclass, field
from typing import Callable

NAME = r"[A-Za-z][A-Za-z0-9_]*"
#: RAPID's reserved words (the language is case-insensitive): no data or routine may be named so
RESERVED = set("""ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF ENDMODULE
ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF INOUT LOCAL MOD MODULE NOSTEPIN NOT
NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN STEP SYSMODULE TEST THEN TO TRAP TRUE TRYNEXT UNDO VAR VIEWONLY
WHILE WITH XOR""".split())
ERRORS = {"ERR_SOCK_CLOSED": 5001, "ERR_SOCK_TIMEOUT": 5002}


class Refused(AssertionError):
    """The module holds something the emulated controller does not run."""


class RapidError(Exception):
    """A RAPID run-time error (an ERRNO value) that an error handler may take."""

    def __init__(self, errno: int) -> None:
        super().__init__(errno)
        self.errno = errno


class _Exit(Exception):
    pass


class _Return(Exception):
    def __init__(self, value=None) -> None:
        self.value = value


@dataclass
class Routine:
    name: str
    params: list[str]
    body: list
    handler: list | None
    func: bool


# ------------------------------------------------------------------ expressions
TOKEN = re.compile(r'\s*(?:(?P<num>\d+\.\d*(?:[eE][-+]?\d+)?|\d+(?:[eE][-+]?\d+)?)|(?P<str>"(?:[^"]|"")*")|'
                   r'(?P<name>[A-Za-z][A-Za-z0-9_.]*)|(?P<op><>|<=|>=|[-+*/=<>(),]))')
BINARY = {"OR": 1, "AND": 2, "=": 3, "<>": 3, "<": 3, ">": 3, "<=": 3, ">=": 3, "+": 4, "-": 4, "*": 5, "/": 5}


def _string_literal(text: str) -> str:
    body = text[1:-1].replace('""', '"')
    if len(body) > 80:
        raise Refused(f"a string literal of {len(body)} characters (RAPID strings hold 80)")
    if "\\" in body.replace("\\0A", ""):
        raise Refused(f"a string escape other than \\0A: {text}")
    return body.replace("\\0A", "\n")


def tokenize(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    # the one optional argument of a function the modules use: GetMotorTorque(\AxisNo:=N)
    text = re.sub(r"GetMotorTorque\(\\AxisNo:=([1-6])\)", r"GetMotorTorque_AxisNo(\1)", text.rstrip())
    while pos < len(text):
        m = TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise Refused(f"cannot read the expression at '{text[pos:]}'")
        kind = m.lastgroup
        value = m.group(kind)
        if kind == "name" and value in ("AND", "OR", "NOT"):
            kind = "op"
        out.append((kind, value))
        pos = m.end()
    return out


class Expression:
    def __init__(self, text: str) -> None:
        self.tokens = tokenize(text)
        self.pos = 0
        self.tree = self.parse(0)
        if self.pos != len(self.tokens):
            raise Refused(f"trailing text in expression '{text}'")

    def peek(self):
        return self.tokens[self.pos] if self.pos < len(self.tokens) else ("end", "")

    def take(self, value=None):
        token = self.peek()
        if value is not None and token[1] != value:
            raise Refused(f"expected '{value}', found '{token[1]}'")
        self.pos += 1
        return token

    def parse(self, level: int):
        left = self.unary()
        while True:
            kind, op = self.peek()
            if kind != "op" or op not in BINARY or BINARY[op] <= level:
                return left
            self.take()
            left = ("bin", op, left, self.parse(BINARY[op]))

    def unary(self):
        kind, value = self.take()
        if kind == "op" and value == "NOT":
            return ("not", self.parse(2))
        if kind == "op" and value == "-":
            return ("neg", self.unary())
        if kind == "op" and value == "(":
            inner = self.parse(0)
            self.take(")")
            return inner
        if kind == "num":
            return ("const", float(value))
        if kind == "str":
            return ("const", _string_literal(value))
        if kind == "name":
            if self.peek()[1] == "(":
                self.take("(")
                args = []
                while self.peek()[1] != ")":
                    args.append(self.parse(0))
                    if self.peek()[1] == ",":
                        self.take(",")
                self.take(")")
                return ("call", value, args)
            return ("name", value)
        raise Refused(f"unexpected '{value}' in an expression")


# ------------------------------------------------------------------ statements
PATTERNS = [(kind, re.compile(p)) for kind, p in [
    ("if", r"IF (.+) THEN"), ("elseif", r"ELSEIF (.+) THEN"), ("else", r"ELSE"), ("endif", r"ENDIF"),
    ("while", r"WHILE (.+) DO"), ("endwhile", r"ENDWHILE"),
    ("return", r"RETURN(?: (.+))?;"), ("raise", r"RAISE;"), ("exit", r"EXIT;"), ("stop", r"Stop;"),
    ("assign", rf"({NAME}) := (.+);"),
    ("move", rf"MoveAbsJ ({NAME}), (v\d+), (fine|z\d+), ({NAME});"),
    ("wait", r"WaitTime (.+);"),
    ("close", rf"SocketClose ({NAME});"), ("create", rf"SocketCreate ({NAME});"),
    ("connect", rf"SocketConnect ({NAME}), ({NAME}), ({NAME}) \\Time:=(.+);"),
    ("send", rf"SocketSend ({NAME}) \\Str:=(.+);"),
    ("receive", rf"SocketReceive ({NAME}) \\Str:=({NAME}) \\Time:=(.+);"),
    ("tpnum", r"TPWrite (.+) \\Num:=(.+);"), ("tpwrite", r"TPWrite (.+);"),
    ("readfk", rf"TPReadFK ({NAME}), (.+), (\"[^\"]*\"), (\"[^\"]*\"), stEmpty, stEmpty, stEmpty;"),
    ("softact", r"SoftAct (\d), (.+) \\Ramp:=(.+);"), ("softdeact", r"SoftDeact \\Ramp:=(.+);"),
    ("setdo", rf"SetDO ({NAME}), ([01]);"), ("waitdi", rf"WaitDI ({NAME}), ([01]);"),
    ("call", rf"({NAME})(?: ([^,]+))?;"),  # a PROC of the module, with at most one argument
]]
EXPRESSIONS = {"if": (1,), "elseif": (1,), "while": (1,), "return": (1,), "assign": (2,), "wait": (1,),
               "connect": (4,), "send": (2,), "receive": (3,), "tpnum": (1, 2), "tpwrite": (1,), "readfk": (2,),
               "softact": (2, 3), "softdeact": (1,), "call": (2,)}


def _statement(line: str):
    for kind, pattern in PATTERNS:
        m = pattern.fullmatch(line)
        if m is not None:
            groups = list(m.groups())
            for i in EXPRESSIONS.get(kind, ()):
                if groups[i - 1] is not None:
                    groups[i - 1] = Expression(groups[i - 1])
            return (kind, *groups)
    raise Refused(f"a statement the emulated controller does not know: '{line}'")


def _blocks(statements: list, pos: int, ends: tuple[str, ...]):
    """Nest IF and WHILE: ([statement or block], position of the closing statement)."""
    out = []
    while pos < len(statements):
        st = statements[pos]
        if st[0] in ends:
            return out, pos
        if st[0] == "if":
            branches, pos = [], pos
            cond = st[1]
            while True:
                body, pos = _blocks(statements, pos + 1, ("elseif", "else", "endif"))
                branches.append((cond, body))
                closing = statements[pos]
                if closing[0] == "endif":
                    break
                cond = closing[1] if closing[0] == "elseif" else None
            out.append(("ifblock", branches))
        elif st[0] == "while":
            body, pos = _blocks(statements, pos + 1, ("endwhile",))
            out.append(("whileblock", st[1], body))
        elif st[0] in ("elseif", "else", "endif", "endwhile"):
            raise Refused(f"a stray {st[0].upper()}")
        else:
            out.append(st)
        pos += 1
    if ends:
        raise Refused(f"no {' or '.join(e.upper() for e in ends)}")
    return out, pos


@dataclass
class Controller:
    """Runs a module: ``reading(index)`` gives CJointT's joints (deg) at jointtarget ``index`` (0-based)."""

    text: str
    reading: Callable[[int], list[float]]
    on_stop: Callable[["Controller"], None] = lambda c: None
    on_choice: Callable[["Controller", str], int] | None = None
    on_send: Callable[["Controller", str], None] = lambda c, s: None
    torques: Callable[[int], list[float]] | None = None
    pendant: list[str] = field(default_factory=list)
    moves: list[str] = field(default_factory=list)
    waited: float = 0.0
    stops: int = 0

    def __post_init__(self) -> None:
        self.consts: dict[str, object] = {}
        self.globals: dict[str, object] = {}
        self.targets: dict[str, tuple[int, list[float]]] = {}
        #: per jointtarget its external axes (deg) that are there (not 9E9)
        self.external_axes: dict[str, list[float]] = {}
        self.routines: dict[str, Routine] = {}
        self.tool: str | None = None
        self.sockets: dict[str, socket.socket | None] = {}
        self.position: int | None = None
        self.soft_at: str | None = None
        self.soft_axes: set[int] = set()
        self.errno = 0
        self.outputs: dict[str, int] = {}
        self._load()

    # ------------------------------------------------------------ loading
    def _name(self, name: str) -> str:
        if len(name) > 32:
            raise Refused(f"a name longer than 32 characters: {name}")
        if name.upper() in RESERVED:
            raise Refused(f"a reserved word as a name: {name}")
        return name

    def _load(self) -> None:
        lines = [ln.strip() for ln in self.text.splitlines()]
        lines = [ln for ln in lines if ln and not ln.startswith("!")]
        if not re.fullmatch(rf"MODULE {NAME}", lines[0]) or lines[-1] != "ENDMODULE":
            raise Refused("not MODULE name ... ENDMODULE")
        self._name(lines[0].split()[1])
        k = 1
        while k < len(lines) - 1:
            line = lines[k]
            m = re.fullmatch(rf"CONST jointtarget ({NAME}):=\[\[([^\]]*)\],\[([^\]]*)\]\];", line)
            if m:
                axes = [float(v) for v in m.group(2).split(",")]
                ext = m.group(3).split(",")
                used = [v for v in ext if v != "9E9"]
                if len(axes) != 6 or len(ext) != 6 or ext[len(used):] != ["9E9"] * (6 - len(used)) or not all(
                        re.fullmatch(r"-?\d+\.\d{6}", v) for v in used):
                    raise Refused(f"a jointtarget that is not six axes and its first external axes (deg, the "
                                  f"others 9E9): {line}")
                self.targets[self._name(m.group(1))] = (len(self.targets), axes)
                self.external_axes[m.group(1)] = [float(v) for v in used]
                k += 1
                continue
            m = re.fullmatch(rf"PERS tooldata ({NAME}):=\[TRUE,\[\[([^\]]*)\],\[1,0,0,0\]\],\[([\d.]+),\[([^\]]*)\],"
                             r"\[1,0,0,0\],0,0,0\]\];", line)
            if m:
                if float(m.group(3)) <= 0:
                    raise Refused("a tool without a load")
                self.tool = self._name(m.group(1))
                k += 1
                continue
            m = re.fullmatch(rf"CONST (string|num|dnum) ({NAME}):=(.+);", line)
            if m:
                self.consts[self._name(m.group(2))] = self.eval(Expression(m.group(3)).tree, {})
                k += 1
                continue
            m = re.fullmatch(rf"VAR (socketdev|string|jointtarget|num|bool) ({NAME});", line)
            if m:
                self.globals[self._name(m.group(2))] = {"socketdev": None, "string": "", "jointtarget": None,
                                                        "num": 0.0, "bool": False}[m.group(1)]
                k += 1
                continue
            m = re.fullmatch(rf"(PROC|FUNC (?:string|bool|num)) ({NAME})\(([^)]*)\)", line)
            if m:
                end = "ENDPROC" if m.group(1) == "PROC" else "ENDFUNC"
                stop = lines.index(end, k)
                body = lines[k + 1:stop]
                handler = None
                if "ERROR" in body:
                    cut = body.index("ERROR")
                    body, handler = body[:cut], body[cut + 1:]
                params = [self._name(p.split()[-1]) for p in m.group(3).split(",") if p.strip()]
                for p in m.group(3).split(","):
                    if p.strip() and not re.fullmatch(rf"(num|string) {NAME}", p.strip()):
                        raise Refused(f"a parameter the emulated controller does not know: {p}")
                self.routines[self._name(m.group(2))] = Routine(
                    m.group(2), params, self._body(body), None if handler is None else self._body(handler),
                    m.group(1) != "PROC")
                k = stop + 1
                continue
            raise Refused(f"a declaration the emulated controller does not know: '{line}'")

    def _body(self, lines: list[str]) -> list:
        locals_, k = [], 0
        while k < len(lines) and lines[k].startswith("VAR "):
            m = re.fullmatch(rf"VAR (string|num) ({NAME});", lines[k])
            if m is None:
                raise Refused(f"a local declaration the emulated controller does not know: '{lines[k]}'")
            locals_.append(("local", self._name(m.group(2)), "" if m.group(1) == "string" else 0.0))
            k += 1
        body, _ = _blocks([_statement(ln) for ln in lines[k:]], 0, ())
        return locals_ + body

    # ------------------------------------------------------------ running
    def _check_calls(self, statements: list) -> None:
        for st in statements:
            if st[0] == "call" and (st[1] not in self.routines or self.routines[st[1]].func):
                raise Refused(f"a call of {st[1]}, which is no PROC of the module")
            if st[0] == "ifblock":
                for _, body in st[1]:
                    self._check_calls(body)
            if st[0] == "whileblock":
                self._check_calls(st[2])

    def run(self) -> None:
        for routine in self.routines.values():
            self._check_calls(routine.body + (routine.handler or []))
        try:
            self.call("main", [])
        except _Exit:
            pass

    def call(self, name: str, args: list):
        routine = self.routines.get(name)
        if routine is None:
            raise Refused(f"a call of a routine that is not declared: {name}")
        if len(args) != len(routine.params):
            raise Refused(f"{name} takes {len(routine.params)} argument(s), given {len(args)}")
        frame = dict(zip(routine.params, args, strict=True))
        try:
            self.block(routine.body, frame)
        except _Return as r:
            return r.value
        except RapidError as exc:
            if routine.handler is None:
                raise
            self.errno = exc.errno
            try:
                self.block(routine.handler, frame)
            except _Return as r:
                return r.value
            raise Refused(f"{name}'s error handler ends without RETURN or RAISE") from None
        if routine.func:
            raise Refused(f"FUNC {name} ends without RETURN")
        return None

    def block(self, statements: list, frame: dict) -> None:
        for st in statements:
            self.execute(st, frame)

    def _set(self, name: str, value, frame: dict) -> None:
        if isinstance(value, str) and len(value) > 80:
            raise Refused(f"a string of {len(value)} characters for {name} (RAPID strings hold 80)")
        if name in frame:
            frame[name] = value
        elif name in self.globals:
            self.globals[name] = value
        else:
            raise Refused(f"an assignment to {name}, which is no variable")

    def execute(self, st, frame: dict) -> None:
        kind = st[0]
        ev = lambda e: self.eval(e.tree, frame)  # noqa: E731
        if kind == "local":
            frame[st[1]] = st[2]
        elif kind == "ifblock":
            for cond, body in st[1]:
                if cond is None or self._bool(ev(cond)):
                    self.block(body, frame)
                    break
        elif kind == "whileblock":
            while self._bool(ev(st[1])):
                self.block(st[2], frame)
        elif kind == "return":
            raise _Return(None if st[1] is None else ev(st[1]))
        elif kind == "raise":
            raise RapidError(self.errno)
        elif kind == "exit":
            raise _Exit()
        elif kind == "stop":
            self.stops += 1
            if self.stops > 50:
                raise Refused(f"stopped {self.stops} times (the pendant's last lines: {self.pendant[-2:]})")
            self.on_stop(self)
        elif kind == "assign":
            self._set(st[1], ev(st[2]), frame)
        elif kind == "move":
            if st[1] not in self.targets or st[4] != self.tool:
                raise Refused(f"MoveAbsJ to {st[1]} with tool {st[4]}: not declared")
            self.position = self.targets[st[1]][0]
            self.moves.append(st[1])
        elif kind == "wait":
            self.waited += float(ev(st[1]))
        elif kind == "close":
            sock = self.sockets.get(st[1])
            if sock is not None:
                sock.close()
            self.sockets[st[1]] = None
        elif kind == "create":
            if self.sockets.get(st[1]) is not None:
                raise Refused(f"SocketCreate {st[1]}: already created")
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # a row's parts go out at once
            self.sockets[st[1]] = sock
        elif kind == "connect":
            sock = self._socket(st[1])
            sock.settimeout(float(ev(st[4])))
            try:
                sock.connect((self.eval(("name", st[2]), frame), int(self.eval(("name", st[3]), frame))))
            except TimeoutError:
                raise RapidError(ERRORS["ERR_SOCK_TIMEOUT"]) from None
            except OSError:
                raise RapidError(ERRORS["ERR_SOCK_CLOSED"]) from None
        elif kind == "send":
            text = ev(st[2])
            self.on_send(self, text)
            try:
                self._socket(st[1]).sendall(text.encode("ascii"))
            except OSError:
                raise RapidError(ERRORS["ERR_SOCK_CLOSED"]) from None
        elif kind == "receive":
            sock = self._socket(st[1])
            sock.settimeout(float(ev(st[3])))
            try:
                data = sock.recv(80)
            except TimeoutError:
                raise RapidError(ERRORS["ERR_SOCK_TIMEOUT"]) from None
            except OSError:
                raise RapidError(ERRORS["ERR_SOCK_CLOSED"]) from None
            if not data:
                raise RapidError(ERRORS["ERR_SOCK_CLOSED"])
            self._set(st[2], data.decode("ascii"), frame)
        elif kind in ("tpwrite", "tpnum"):
            text = ev(st[1])
            if not isinstance(text, str) or len(text) > 80:
                raise Refused(f"TPWrite of {text!r}")
            self.pendant.append(text + (f" {ev(st[2]):g}" if kind == "tpnum" else ""))
        elif kind == "readfk":
            if self.on_choice is None:
                raise Refused(f"the operator was asked: {ev(st[2])} (after {self.pendant[-2:]})")
            self._set(st[1], float(self.on_choice(self, ev(st[2]))), frame)
        elif kind == "softact":
            softness, ramp = float(ev(st[2])), float(ev(st[3]))
            if not (0 <= softness <= 100 and ramp >= 100):
                raise Refused(f"SoftAct softness {softness}, ramp {ramp}")
            name = self.moves[-1]
            if self.soft_axes and self.soft_at != name:
                raise Refused("SoftAct at another target while axes are soft")
            self.soft_at = name
            self.soft_axes.add(int(st[1]))
        elif kind == "softdeact":
            if self.moves[-1] != self.soft_at or len(self.soft_axes) != 6:
                raise Refused(f"SoftDeact at {self.moves[-1]}, softened at {self.soft_at} ({self.soft_axes})")
            self.soft_axes, self.soft_at = set(), None
        elif kind == "setdo":
            self.outputs[st[1]] = int(st[2])
            self.last_output = int(st[2])
        elif kind == "waitdi":  # the tool changer answers the last output set
            if getattr(self, "last_output", None) != int(st[2]):
                raise Refused(f"WaitDI {st[1]}, {st[2]} would wait for ever")
        elif kind == "call":
            args = [] if st[2] is None else [ev(st[2])]
            if self.routines.get(st[1]) is None or self.routines[st[1]].func:
                raise Refused(f"a call of {st[1]}, which is no PROC")
            self.call(st[1], args)
        else:  # pragma: no cover
            raise Refused(f"statement {kind}")

    def _socket(self, name: str) -> socket.socket:
        sock = self.sockets.get(name)
        if sock is None:
            raise RapidError(ERRORS["ERR_SOCK_CLOSED"])
        return sock

    @staticmethod
    def _bool(value) -> bool:
        if not isinstance(value, bool):
            raise Refused(f"a condition that is not a bool: {value!r}")
        return value

    def eval(self, node, frame: dict):
        kind = node[0]
        if kind == "const":
            return node[1]
        if kind == "name":
            name = node[1]
            if "." in name:
                base, *path = name.split(".")
                value = self.eval(("name", base), frame)
                if len(path) == 2 and path[0] == "extax" and re.fullmatch(r"eax_[a-f]", path[1]):
                    axis = "abcdef".index(path[1][-1])
                    if axis >= len(value) - 6:
                        raise Refused(f"{name}: an external axis the jointtarget moved to has not (9E9)")
                    return value[6 + axis]
                if path[:1] != ["robax"] or len(path) != 2 or not re.fullmatch(r"rax_[1-6]", path[1]):
                    raise Refused(f"a component the emulated controller does not know: {name}")
                return value[int(path[1][-1]) - 1]
            for scope in (frame, self.globals, self.consts):
                if name in scope:
                    return scope[name]
            if name in ("TRUE", "FALSE"):
                return name == "TRUE"
            if name == "ERRNO":
                return float(self.errno)
            if name in ERRORS:
                return float(ERRORS[name])
            raise Refused(f"an unknown name: {name}")
        if kind == "not":
            return not self._bool(self.eval(node[1], frame))
        if kind == "neg":
            return -self.eval(node[1], frame)
        if kind == "bin":
            op, a, b = node[1], self.eval(node[2], frame), self.eval(node[3], frame)  # RAPID evaluates both sides
            if op in ("AND", "OR"):
                return (self._bool(a) and self._bool(b)) if op == "AND" else (self._bool(a) or self._bool(b))
            if op == "+" and isinstance(a, str) and isinstance(b, str):
                out = a + b
                if len(out) > 80:
                    raise Refused(f"a string of {len(out)} characters")
                return out
            if isinstance(a, str) != isinstance(b, str) or isinstance(a, bool) or isinstance(b, bool):
                if op not in ("=", "<>"):
                    raise Refused(f"'{op}' between {a!r} and {b!r}")
            return {"=": lambda: a == b, "<>": lambda: a != b, "<": lambda: a < b, ">": lambda: a > b,
                    "<=": lambda: a <= b, ">=": lambda: a >= b, "+": lambda: a + b, "-": lambda: a - b,
                    "*": lambda: a * b, "/": lambda: a / b}[op]()
        if kind == "call":
            return self.function(node[1], node[2], frame)
        raise Refused(f"expression {kind}")  # pragma: no cover

    def function(self, name: str, args: list, frame: dict):
        if name == "StrToVal":  # StrToVal(Str, Val): Val is the variable it sets
            if len(args) != 2 or args[1][0] != "name":
                raise Refused("StrToVal(string, variable)")
            text = self.eval(args[0], frame)
            ok = re.fullmatch(r"\s*[-+]?\d+(\.\d*)?\s*", text) is not None
            if ok:
                self._set(args[1][1], float(text), frame)
            return ok
        values = [self.eval(a, frame) for a in args]
        if name == "CJointT" and not values:
            if self.position is None:
                raise Refused("CJointT before any move")
            name = next(n for n, (k, _) in self.targets.items() if k == self.position)
            return [float(v) for v in self.reading(self.position)] + self.external_axes[name]
        if name == "GetMotorTorque_AxisNo" and len(values) == 1:
            if self.torques is None or self.position is None:
                raise Refused("GetMotorTorque where the emulated robot has no torques")
            return float(self.torques(self.position)[int(values[0]) - 1])
        if name == "NumToDnum" and len(values) == 1:
            return float(values[0])
        if name == "DNumToStr" and len(values) == 2:
            return self._string(f"{values[0]:.{int(values[1])}f}")
        if name == "StrLen" and len(values) == 1:
            return float(len(values[0]))
        if name == "StrFind" and len(values) == 3:
            text, start, chars = values[0], int(values[1]), values[2]
            if not 1 <= start <= len(text) + 1:
                raise Refused(f"StrFind from {start} in a string of {len(text)}")
            for k in range(start - 1, len(text)):
                if text[k] in chars:
                    return float(k + 1)
            return float(len(text) + 1)
        if name == "StrPart" and len(values) == 3:
            text, start, length = values[0], int(values[1]), int(values[2])
            if start < 1 or length < 0 or start + length - 1 > len(text):
                raise Refused(f"StrPart({text!r}, {start}, {length}) outside the string")
            return text[start - 1:start - 1 + length]
        routine = self.routines.get(name)
        if routine is not None and routine.func:
            return self.call(name, values)
        raise Refused(f"a function the emulated controller does not know: {name}({len(values)} arguments)")

    @staticmethod
    def _string(text: str) -> str:
        if len(text) > 80:
            raise Refused(f"a string of {len(text)} characters")
        return text

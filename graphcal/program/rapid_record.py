"""A RAPID module that records itself: every settled pose sent to ``graphcal record`` (ABB controllers).

:func:`recording_module` writes the program of :mod:`graphcal.program.rapid`
(one ``CONST jointtarget`` per target, ``MoveAbsJ`` through them) with the
recording around it (:mod:`graphcal.program.recording`):

- ``gcConnect`` opens a socket to the server (``SocketCreate``,
  ``SocketConnect`` with a timeout), sends the header and reads ``ready N``:
  the first N recorded targets are passed without a send (a resumed
  recording). A server that is not there is said on the FlexPendant and the
  program stops; Start tries again.
- ``gcRecord k`` after the ``fine`` move of the k-th recorded target waits
  the settle time, reads the joints (``CJointT``), sends them as one row in
  rad (in parts: a RAPID string holds 80 characters) and reads the reply:
  ``ok N``, ``identified N`` (no more rows; the program ends at the next
  dock where the ball-bar is left) or ``error: REASON`` (shown; the operator
  sends the pose again or goes on without it). A lost connection is opened
  again and the pose sent unless the server already holds it.
- The axes are soft (``SoftAct`` on every axis, with a ramp) while the
  ball-bar is held: from the dock where it is taken to the dock where it is
  left, where the robot returns to the joints it was softened at before
  ``SoftDeact``. The ball-bar is taken and left by the operator (``Stop``)
  or by a tool changer's I/O (``SetDO``, ``WaitDI``).

The emitted statements are few and regular (the emulated controller of the
tests runs exactly them). Names are at most 32 characters and string
literals at most 80. Degrees in the RAPID text, rad on the wire.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graphcal.program.options import ProgramError
from graphcal.program.rapid import _no_negative_zero, set_up_comment, target_declarations, target_names
from graphcal.program.recording import NAME, RecordOptions, dock_roles, header, leave_text, softening_targets

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.program.program import Program

#: longest string a RAPID string variable or literal holds
RAPID_STRING = 80
#: percent: the soft servo's ramp (100 is the controller's normal one, more is gentler)
SOFT_RAMP = 150
#: decimals of the joints sent (rad): 1e-9 rad, far below the 1e-4 deg the controller reads to
DECIMALS = 9
#: decimals of the motor torques sent (N m)
TORQUE_DECIMALS = 6


def _string(text: str) -> str:
    """A RAPID string literal (``text`` holds no quote, backslash or control character and fits 80)."""
    if len(text) > RAPID_STRING or '"' in text or "\\" in text or not text.isprintable():
        raise ProgramError(f"a RAPID string must be plain text of at most {RAPID_STRING} characters: {text!r}")
    return f'"{text}"'


def _name(text: str, what: str) -> str:
    if not NAME.fullmatch(text):
        raise ProgramError(f"{what} '{text}' must be a letter then up to 31 letters, digits or _ (a RAPID name)")
    return text


def _support(options: RecordOptions, axes: int, head: str, external: int = 0) -> list[str]:
    """The data and routines of the recording (module level)."""
    tcp_changer = options.tool_changer
    if tcp_changer is not None:
        out_signal, in_signal = (_name(s, "tool_changer signal") for s in tcp_changer)
        take = [f"        SetDO {out_signal}, 1;", f"        WaitDI {in_signal}, 1;"]
        leave = [f"        SetDO {out_signal}, 0;", f"        WaitDI {in_signal}, 0;"]
    else:
        take = [f"        TPWrite {_string('graphcal: take the ball-bar, then press Start')};", "        Stop;"]
        leave = [f"        TPWrite {_string('graphcal: press Start once the ball-bar is in its dock')};",
                 "        Stop;"]
    where = f"{options.host}:{options.port}"
    cells = [f"gcValue(gcNow.robax.rax_{i + 1})" for i in range(axes)]
    cells += [f"gcValue(gcNow.extax.eax_{'abcdef'[j]})" for j in range(external)]  # a positioner's readings
    if options.torques:
        cells += [f"gcTorque(gcTau{i + 1})" for i in range(axes)]
    ends = ['","'] * (len(cells) - 1) + ['"\\0A"']  # a comma after each value, the line feed after the last
    values = [f"        SocketSend gcSock \\Str:={cell} + {end};" for cell, end in zip(cells, ends, strict=True)]
    taus = [f"    VAR num gcTau{i + 1};" for i in range(axes)] if options.torques else []
    read_taus = ([f"        gcTau{i + 1} := GetMotorTorque(\\AxisNo:={i + 1});" for i in range(axes)]
                 if options.torques else [])
    return [
        "    ! the recording: graphcal record's line protocol (header -> ready N; row -> ok N, identified N, error:)",
        f"    CONST string gcHost:={_string(options.host)};",
        f"    CONST num gcPort:={options.port};",
        f"    CONST string gcHeader:={_string(head)};",
        f"    CONST num gcSettle:={options.settle:g};",
        f"    CONST num gcSoftness:={options.softness:g};",
        f"    CONST num gcRamp:={SOFT_RAMP};",
        f"    CONST num gcTimeout:={options.reply_timeout:g};",
        "    CONST dnum gcRad:=0.017453292519943295;",
        "    VAR socketdev gcSock;",
        "    VAR string gcReply;",
        "    VAR jointtarget gcNow;",
        "    VAR num gcStored;",
        "    VAR num gcLost;",
        "    VAR bool gcReady;",
        "    VAR bool gcIdentified;",
        *taus,
        "",
        "    FUNC string gcValue(num deg)",
        f"        RETURN DNumToStr(NumToDnum(deg) * gcRad, {DECIMALS});",
        "    ENDFUNC",
        "",
        "    FUNC string gcTorque(num tau)",
        f"        RETURN DNumToStr(NumToDnum(tau), {TORQUE_DECIMALS});",
        "    ENDFUNC",
        "",
        "    FUNC bool gcStarts(string head)",
        "        IF StrLen(gcReply) < StrLen(head) THEN",
        "            RETURN FALSE;",
        "        ENDIF",
        "        RETURN StrPart(gcReply, 1, StrLen(head)) = head;",
        "    ENDFUNC",
        "",
        "    FUNC num gcNumber(num start)",
        "        VAR num n;",
        "        IF NOT StrToVal(StrPart(gcReply, start, StrLen(gcReply) - start + 1), n) THEN",
        "            RETURN -1;",
        "        ENDIF",
        "        RETURN n;",
        "    ENDFUNC",
        "",
        "    PROC gcReadReply()",
        "        VAR string part;",
        "        SocketReceive gcSock \\Str:=gcReply \\Time:=gcTimeout;",
        "        part := gcReply;",
        '        WHILE StrFind(part, 1, "\\0A") > StrLen(part) DO',
        "            SocketReceive gcSock \\Str:=part \\Time:=gcTimeout;",
        "        ENDWHILE",
        '        gcReply := StrPart(gcReply, 1, StrFind(gcReply, 1, "\\0A") - 1);',
        "    ENDPROC",
        "",
        "    PROC gcTryConnect()",
        "        SocketClose gcSock;",
        "        SocketCreate gcSock;",
        "        SocketConnect gcSock, gcHost, gcPort \\Time:=gcTimeout;",
        '        SocketSend gcSock \\Str:=gcHeader + "\\0A";',
        "        gcReadReply;",
        f"        IF gcStarts({_string('ready ')}) THEN",
        "            gcStored := gcNumber(7);",
        "            gcReady := gcStored >= 0;",
        "        ELSE",
        f"            TPWrite {_string('graphcal: graphcal record refused the header:')};",
        "            TPWrite gcReply;",
        "        ENDIF",
        "    ERROR",
        "        IF ERRNO = ERR_SOCK_CLOSED OR ERRNO = ERR_SOCK_TIMEOUT THEN",
        "            RETURN;",
        "        ENDIF",
        "        RAISE;",
        "    ENDPROC",
        "",
        "    PROC gcConnect()",
        "        gcReady := FALSE;",
        "        WHILE NOT gcReady DO",
        "            gcTryConnect;",
        "            IF NOT gcReady THEN",
        f"                TPWrite {_string(f'graphcal: no graphcal record at {where}')};",
        f"                TPWrite {_string('graphcal: start it (the same command resumes), then press Start')};",
        "                Stop;",
        "            ENDIF",
        "        ENDWHILE",
        "    ENDPROC",
        "",
        "    PROC gcSendPose()",
        "        VAR num answer;",
        *values,
        "        gcReadReply;",
        f"        IF gcStarts({_string('ok ')}) THEN",
        "            gcStored := gcNumber(4);",
        f"        ELSEIF gcStarts({_string('identified ')}) THEN",
        "            gcStored := gcNumber(12);",
        "            gcIdentified := TRUE;",
        "        ELSE",
        f"            TPWrite {_string('graphcal: the pose was not stored; graphcal record says:')};",
        "            TPWrite gcReply;",
        f"            TPReadFK answer, {_string('graphcal: send the pose again, or go on without it?')}, "
        f"{_string('Again')}, {_string('Skip')}, stEmpty, stEmpty, stEmpty;",
        "            IF answer = 2 THEN",
        "                gcLost := gcLost + 1;",
        "            ENDIF",
        "        ENDIF",
        "    ERROR",
        "        IF ERRNO = ERR_SOCK_CLOSED OR ERRNO = ERR_SOCK_TIMEOUT THEN",
        f"            TPWrite {_string('graphcal: the connection to graphcal record was lost')};",
        "            gcConnect;",
        "            RETURN;",
        "        ENDIF",
        "        RAISE;",
        "    ENDPROC",
        "",
        "    PROC gcRecord(num k)",
        "        IF gcIdentified OR k <= gcStored + gcLost THEN",
        "            RETURN;",
        "        ENDIF",
        "        WaitTime gcSettle;",
        "        gcNow := CJointT();",
        *read_taus,
        "        WHILE NOT gcIdentified AND k > gcStored + gcLost DO",
        "            gcSendPose;",
        "        ENDWHILE",
        "    ENDPROC",
        "",
        "    PROC gcSoften()",
        *[f"        SoftAct {i + 1}, gcSoftness \\Ramp:=gcRamp;" for i in range(axes)],
        "    ENDPROC",
        "",
        "    PROC gcHarden()",
        "        SoftDeact \\Ramp:=gcRamp;",
        "    ENDPROC",
        "",
        "    PROC gcTake()",
        *take,
        "    ENDPROC",
        "",
        "    PROC gcLeave()",
        *leave,
        "        SocketClose gcSock;",
        "    ENDPROC",
        "",
        "    PROC gcFinish()",
        "        SocketClose gcSock;",
        f"        TPWrite {_string('graphcal: the program ends; poses stored:')} \\Num:=gcStored;",
        "        EXIT;",
        "    ENDPROC",
    ]


def recording_module(program: Program, options: RecordOptions, module: str = "GraphcalBallbar",
                     speed: str = "v50", transport_speed: str = "v100", external: np.ndarray | None = None,
                     notes: dict[int, str] | None = None, leave: dict[int, str] | None = None) -> str:
    """The program as a RAPID module that records every recorded target to ``graphcal record``.

    ``options`` (:class:`~graphcal.program.recording.RecordOptions`): the
    server's address, the settle time, the softness, the tool's load and the
    tool changer. The tool ``gcBall`` is the program's ball (TCP in mm) with
    ``options.tool_mass`` at the ball. ``external`` (N, m) rad: a positioner's
    readings per target, in the jointtargets' external axes, and each recorded
    pose sends the controller's external axes with its joints (``e1..em``);
    ``notes``: comments before some targets' moves, by index; ``leave``: what the
    operator is told at some leave docks, by index.
    """
    _name(module, "RAPID module name")
    axes = program.joints.shape[1]
    if axes != 6:
        raise ProgramError(f"a RAPID recording module is for six-axis robots; this program has {axes} joints")
    roles = dock_roles(program.kinds, program.passes)
    back = softening_targets(program, roles)
    m = 0 if external is None else int(np.shape(external)[1])
    head = ",".join(header(program, options.torques, m))
    names = target_names(program)
    tcp = ",".join(f"{_no_negative_zero(v * 1e3, 4):.4f}" for v in program.model().tool)
    changer = (f"tool changer I/O {options.tool_changer[0]} (out) and {options.tool_changer[1]} (in)"
               if options.tool_changer else "the operator (Stop at every dock)")
    lines = [
        f"MODULE {module}",
        "    ! Double ball-bar calibration program that records itself, generated by graphcal.",
        set_up_comment(program),
        f"    ! {program.n_targets} joint targets (deg): {program.n_recorded} recorded, each sent to graphcal "
        f"record at {options.host}:{options.port}",
        f"    ! settle {options.settle:g} s before each reading; soft servo {options.softness:g} % on every axis "
        f"while the ball-bar is held; ball-bar taken and left by {changer}",
        "    ! Needs socket messaging (RobotWare 6: option 616-1 PC Interface; RobotWare 5: 672-1 Socket",
        "    ! Messaging) and dnum (RobotWare 5.60 or later). Start graphcal record with the experiment.toml",
        "    ! written beside this module before the program.",
    ]
    lines += target_declarations(program, names, external)
    lines.append(f"    PERS tooldata gcBall:=[TRUE,[[{tcp}],[1,0,0,0]],"
                 f"[{options.tool_mass:g},[{tcp}],[1,0,0,0],0,0,0]];")
    lines += ["", *_support(options, axes, head, m), "", "    PROC main()",
              "        gcLost := 0;", "        gcIdentified := FALSE;",
              "        ! the server first: it must be there before the ball-bar is taken",
              "        gcConnect;", "        SocketClose gcSock;"]
    move = {"spiral": (speed, "fine"), "transport": (transport_speed, "z5")}
    recorded = 0
    previous = None
    last_leave = max((k for k, r in roles.items() if r == "leave"), default=-1)
    for k, (name, kind) in enumerate(zip(names, program.kinds, strict=True)):
        label = f"spiral {program.spiral[k]}" if kind == "spiral" else kind
        if notes and k in notes:
            lines.append(f"        ! {notes[k]}")
        if label != previous and kind != "dock":
            lines.append(f"        ! {label}")
        previous = label
        v, zone = move.get(kind, (speed, "fine"))
        lines.append(f"        MoveAbsJ {name}, {v}, {zone}, gcBall;")
        if kind == "spiral":
            recorded += 1
            lines.append(f"        gcRecord {recorded};")
        role = roles.get(k)
        if role == "take":
            lines += [f"        ! pass {int(program.passes[k]) + 1}: take the ball-bar, connect, soften",
                      "        gcTake;", "        gcConnect;", "        gcSoften;"]
        elif role == "leave":
            # hardened at the very jointtarget it was softened at (a move of nothing when the joints agree)
            lines.append(f"        MoveAbsJ {names[back[k]]}, {speed}, fine, gcBall;")
            text = (leave or {}).get(k) or leave_text(program, roles, k)
            lines += ["        gcHarden;", f"        TPWrite {_string(text)};",
                      "        gcLeave;"]
            if k != last_leave:
                lines += ["        IF gcIdentified THEN", "            gcFinish;", "        ENDIF"]
    lines += ["        gcFinish;", "    ENDPROC", "ENDMODULE", ""]
    return "\n".join(lines)

"""The command line's names for the library's parameters: an error that names a parameter is shown with its flag.

The library's messages name its parameters (``refine takes the number of best positions to re-plan``),
each marked with :func:`graphcal.errors.param`; :func:`shown` writes each as the flag that sets it
(:data:`FLAGS`), so the command line's user reads ``--refine takes ...``. A parameter with no flag keeps
its name.
"""

from __future__ import annotations

from graphcal.errors import GraphcalError

#: library parameter -> the flag that sets it, for every parameter a library message may name
FLAGS: dict[str, str] = {
    "against_thesis=False": "--no-reference",
    "allow_remote": "--allow-remote",
    "at": "--at",
    "band": "--band",
    "centre": "--centre",
    "compliance": "--compliance",
    "compliance=False": "--no-compliance",
    "distance": "--distance",
    "distance_sigma": "--distance-sigma",
    "fix": "--fix",
    "fixed": "--fixed",
    "force": "--force",
    "free": "--free",
    "friction": "--friction",
    "gravity": "--gravity",
    "inertials": "--inertials",
    "isotropic_sigma": "--isotropic-noise",
    "limits": "--limits",
    "jobs": "--jobs",
    "joint_noise": "--joint-noise",
    "joint_speed": "--joint-speed",
    "listen": "--listen",
    "n_poses": "--poses",
    "noise": "--noise",
    "nominal": "--nominal",
    "noise_orientation": "--noise-orientation",
    "noise_position": "--noise-position",
    "out_dir": "--out",
    "overwrite": "--overwrite",
    "path": "--path",
    "quantum": "--quantum",
    "positioner": "--positioner",
    "priors": "--prior",
    "experiment": "--experiment",
    "stations": "--station",
    "gimbal": "--gimbal",
    "refine": "--refine",
    "repeats": "--repeats",
    "robot": "--robot",
    "scheduler": "--scheduler",
    "seed": "--seed",
    "side": "--side",
    "tip": "--tip",
    "tls_ca_file": "--tls-ca-file",
    "tls_cert": "--tls-cert",
    "tls_key": "--tls-key",
    "tool": "--tool",
    "torque_noise": "--torque-noise",
    "train_size": "--train-size",
    "truth": "--truth",
}


#: command -> library parameter -> flag, where a command's flag for a parameter is not :data:`FLAGS`'s
BY_COMMAND: dict[str, dict[str, str]] = {
    "identifiability": {"parameters": "--free"},
    "simulate": {"listen": "--stream"},
}


def shown(exc: GraphcalError, command: str | None = None) -> str:
    """The message of ``exc`` with every parameter it names written as its flag (``command``'s own first)."""
    own = BY_COMMAND.get(command or "", {})
    return exc.renamed(lambda name: own.get(name, FLAGS.get(name, name)))
